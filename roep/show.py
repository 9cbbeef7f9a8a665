"""Draw the 12 viewpoints of one sampled scene in a grid.

    python -m roep.show --level L3 --seed 0 --out scene.png
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from roep.io import atomic_path
from roep.scenes import LEVEL_NAMES, LEVELS, SceneSampler
from roep.scenes.geometry import NUM_VIEWS, VIEW_STEP


def draw_views(scene, renderer, out: Path, title: str | None = None) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, axes = plt.subplots(3, 4, figsize=(12, 9.6))
    for view, ax in enumerate(axes.flat):
        rgb, visible = renderer.render(scene, view)
        ax.imshow(rgb)
        ax.set_axis_off()
        pixels = ", ".join(f"{n} {p}px" for n, p in visible.items())
        ax.set_title(f"view {view} ({np.rad2deg(view * VIEW_STEP):.0f} deg)\n{pixels}", fontsize=8)
    names = " + ".join(scene.names)
    fig.suptitle(title or f"query: {scene.query}?  label: {'yes' if scene.label else 'no'}  kind: {scene.kind}\n"
                          f"on the table: {names}", fontsize=12)
    fig.tight_layout()
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=90)
    plt.close(fig)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--level", default="L3", help=f"one of {', '.join(LEVELS)}")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--resolution", type=int, default=256)
    parser.add_argument("--out", type=Path, default=Path("outputs/show.png"))
    args = parser.parse_args(argv)
    try:
        sampler = SceneSampler(args.level, seed=args.seed)
        from roep.env.renderer import TabletopRenderer

        renderer = TabletopRenderer(args.resolution)
    except (ValueError, RuntimeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    scene = sampler.sample()
    out = draw_views(scene, renderer, args.out)
    print(f"{LEVEL_NAMES[args.level]} seed {args.seed}: wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
