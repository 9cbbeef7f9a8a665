"""Draw the 12 viewpoints of one sampled scene in a grid.

    python -m roep.show --level L3 --seed 0 --out scene.png
    python -m roep.show --object marble --out marble.png   (the object alone at the table's centre)
    python -m roep.show --catalog --out objects.png
    python -m roep.show --framings --level L2 --out framing.png   (square 128 px against table 160 px frames)
    python -m roep.show --framing table --resolution 160 --out scene.png
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from roep.io import atomic_path
from roep.scenes import LEVEL_NAMES, LEVELS, Scene, SceneSampler
from roep.scenes.geometry import PLACEMENT_RADIUS, VIEW_STEP


def pyplot():
    """matplotlib.pyplot with the file-only Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, out: Path, dpi: int = 90, top: float = 1.0) -> Path:
    """Lay out (below `top`, a share of the height, to leave room for a suptitle), write atomically
    and close."""
    fig.tight_layout(rect=(0, 0, 1, top))
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=dpi)
    pyplot().close(fig)
    return out


def animate(panels, out: Path, seconds_per_frame: float = 0.9, figsize=(3.2, 3.6), fontsize: int = 8) -> Path:
    """An animated GIF of (pixels, title) panels, one frame each, the last held three times as long;
    written atomically."""
    import numpy as np
    from PIL import Image

    plt = pyplot()
    images = []
    for pixels, title in panels:
        fig, ax = plt.subplots(figsize=figsize)
        ax.imshow(pixels)
        ax.set_axis_off()
        ax.set_title(title, fontsize=fontsize)
        fig.tight_layout()
        fig.canvas.draw()
        images.append(Image.fromarray(np.asarray(fig.canvas.buffer_rgba())[..., :3]))
        plt.close(fig)
    with atomic_path(out) as tmp:
        durations = [int(1000 * seconds_per_frame)] * (len(images) - 1) + [int(3000 * seconds_per_frame)]
        images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:], duration=durations, loop=0)
    return out


def draw_views(scene, renderer, out: Path, title: str | None = None) -> Path:
    import numpy as np

    fig, axes = pyplot().subplots(3, 4, figsize=(12, 9.6))
    for view, ax in enumerate(axes.flat):
        rgb, visible = renderer.render(scene, view)
        ax.imshow(rgb)
        ax.set_axis_off()
        pixels = ", ".join(f"{n} {p}px" for n, p in visible.items())
        ax.set_title(f"view {view} ({np.rad2deg(view * VIEW_STEP):.0f} deg)\n{pixels}", fontsize=8)
    names = " + ".join(scene.names)
    fig.suptitle(title or f"query: {scene.query}?  label: {'yes' if scene.label else 'no'}  kind: {scene.kind}\n"
                          f"on the table: {names}", fontsize=12)
    return save_figure(fig, out)


def draw_catalog(renderer, out: Path, yaw: float = 0.6) -> Path:
    """Every object alone at the near edge of the table, cropped around its silhouette."""
    import numpy as np

    from roep.objects import CATALOG, NAMES

    fig, axes = pyplot().subplots(3, 7, figsize=(14, 6.4))
    for name, ax in zip(NAMES, axes.flat):
        scene = Scene(((name, PLACEMENT_RADIUS - CATALOG[name].footprint_radius, 0.0, yaw),), name, True, "one")
        rgb, _ = renderer.render(scene, 0)
        rows, cols = np.nonzero(renderer.segmentation() == renderer.actor_id(name))
        half = max(np.ptp(rows), np.ptp(cols)) // 2 + 4
        cy, cx = (rows.min() + rows.max()) // 2, (cols.min() + cols.max()) // 2
        crop = rgb[max(cy - half, 0): cy + half, max(cx - half, 0): cx + half]
        ax.imshow(crop)
        ax.set_axis_off()
        ax.set_title(f"{name}\n{CATALOG[name].category}, {CATALOG[name].height * 100:.1f} cm", fontsize=9)
    fig.suptitle("The 21 objects of Table I, each alone at the near edge of the table (view 0, cropped)")
    return save_figure(fig, out)


def draw_framings(sampler, out: Path, count: int = 4, framings=(("square", 128), ("table", 160))) -> Path:
    """The same scenes and views in each (framing, width) of `framings`, at their true pixel sizes:
    where the pixels go, and how many fall on each object."""
    import numpy as np

    from roep.env.renderer import TabletopRenderer

    renderers = [TabletopRenderer(width, framing=framing) for framing, width in framings]
    fig, axes = pyplot().subplots(count, len(framings), figsize=(4.2 * len(framings), 3.3 * count), squeeze=False)
    for row in range(count):
        scene, view = sampler.sample(), (row * 5) % 12
        for ax, renderer in zip(axes[row], renderers):
            rgb, visible = renderer.render(scene, view)
            canvas = np.full((max(r.height for r in renderers), max(r.width for r in renderers), 3), 255, np.uint8)
            canvas[:renderer.height, :renderer.width] = rgb  # true size: the white is pixels not rendered
            ax.imshow(canvas, interpolation="nearest")
            ax.set_axis_off()
            pixels = ", ".join(f"{n} {p} px" for n, p in visible.items())
            ax.set_title(f"{renderer.framing} {renderer.width}x{renderer.height} ({renderer.width * renderer.height} px), "
                         f"view {view}\n{pixels}", fontsize=8)
    fig.suptitle("Where the pixels go: the same scenes framed square and to the table (roep.scenes.geometry)")
    return save_figure(fig, out, top=0.97)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--level", default="L3", help=f"one of {', '.join(LEVELS)}")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--resolution", type=int, default=256)
    parser.add_argument("--out", type=Path, default=Path("outputs/show.png"))
    parser.add_argument("--object", help="draw this object alone instead of a sampled scene")
    parser.add_argument("--catalog", action="store_true", help="draw the 21 objects instead of a scene")
    parser.add_argument("--framing", default="square", help="square | table (profile.framing)")
    parser.add_argument("--framings", action="store_true",
                        help="draw four scenes square at 128 px and framed to the table at 160 px, side by side")
    args = parser.parse_args(argv)
    try:
        sampler = SceneSampler(args.level, seed=args.seed)
        if args.object is not None:
            from roep.objects import get_object

            alone = Scene(((get_object(args.object).name, 0.0, 0.0, 0.6),), args.object, True, "one")
        from roep.env.renderer import TabletopRenderer

        renderer = TabletopRenderer(args.resolution, framing=args.framing)
    except (ValueError, RuntimeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.framings:
        print(f"framings: wrote {draw_framings(sampler, args.out)}")
        return 0
    if args.catalog:
        print(f"catalogue: wrote {draw_catalog(renderer, args.out)}")
        return 0
    scene = alone if args.object is not None else sampler.sample()
    out = draw_views(scene, renderer, args.out)
    print(f"{args.object or LEVEL_NAMES[args.level]} seed {args.seed}: wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
