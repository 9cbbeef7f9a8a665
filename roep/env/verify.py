"""Check the scene generator's geometric occlusion claims against the renderer's segmentation.

    python -m roep.env.verify --level L3 --scenes 1000 [--profile quick]

--profile NAME checks the frames that profile's runs see (its framing, conf/profile/NAME.yaml), at
--resolution (256 px by default: fine enough to count the few pixels a hidden object keeps).
--appearance random renders each scene in its drawn looks, camera jitter included (the claims are
made with the fixed camera).

For each object a scene claims hidden (two_occluded's smaller one; each hidden object of L5's and L6's
layouts): its pixels at view 0 divided by its pixels with every other object removed (the target is
at most 0.5 in at least 95% of them). For each object claimed in view: whether it shows at least one
pixel at view 0 (the target is 100%).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import yaml
from tqdm import tqdm

from roep.cli import CONF, group_options
from roep.io import atomic_write_text
from roep.scenes import LEVELS, Scene, SceneSampler, check_level
from roep.scenes.appearance import check_appearance
from roep.scenes.layouts import hidden_indices

from .renderer import TabletopRenderer

MAX_VISIBLE_RATIO = 0.5


def claims(renderer: TabletopRenderer, scene: Scene) -> tuple[list[float], list[bool]]:
    """For each object the scene claims hidden, its visible pixels at view 0 relative to its pixels
    with every other object removed; for each object it claims in view, whether it shows at least
    one pixel there."""
    _, visible = renderer.render(scene, 0)
    hidden = hidden_indices(scene.kind)
    ratios = []
    for i in hidden:
        name = scene.objects[i][0]
        _, unoccluded = renderer.render(dataclasses.replace(scene, objects=(scene.objects[i],)), 0)
        ratios.append(visible[name] / max(unoccluded[name], 1))
    return ratios, [visible[o[0]] > 0 for i, o in enumerate(scene.objects) if i not in hidden]


def verify(level: str, scenes: int, seed: int, renderer: TabletopRenderer, progress: bool = True,
           appearance: str = "fixed") -> dict:
    """Rates over the objects of `scenes` sampled scenes of `level`: those claimed hidden, those in view."""
    sampler = SceneSampler(level, seed=seed, appearance=appearance)
    ratios, visible = [], []
    for _ in tqdm(range(scenes), desc=f"verify {level}", disable=not progress, leave=False):
        hidden, shown = claims(renderer, scene=sampler.sample())
        ratios += hidden
        visible += shown
    out = {"level": level, "scenes": scenes, "seed": seed, "resolution": renderer.resolution,
           "framing": renderer.framing, "appearance": appearance}
    if ratios:
        r = np.asarray(ratios)
        out.update(occluded_objects=len(r), occluded_rate=float((r <= MAX_VISIBLE_RATIO).mean()),
                   occluded_ratio_mean=float(r.mean()), occluded_ratio_p95=float(np.quantile(r, 0.95)))
    if visible:
        out.update(visible_objects=len(visible), visible_rate=float(np.mean(visible)))
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--level", action="append", help=f"one of {', '.join(LEVELS)} (repeatable; default L2 and L3)")
    parser.add_argument("--scenes", type=int, default=500)
    parser.add_argument("--seed", type=int, default=12345)
    parser.add_argument("--resolution", type=int, default=256)
    parser.add_argument("--framing", default="square", help="square | table (profile.framing)")
    parser.add_argument("--profile", help="smoke | quick | paper: that profile's framing (instead of --framing)")
    parser.add_argument("--appearance", default="fixed", help="fixed | random (env.appearance)")
    parser.add_argument("--out", type=Path, help="also write the rates, per level, to this JSON file")
    args = parser.parse_args(argv)
    levels = args.level or ["L2", "L3"]
    if args.scenes < 1:
        print(f"error: --scenes must be >= 1, got {args.scenes}", file=sys.stderr)
        return 2
    try:
        for level in levels:
            check_level(level)
        check_appearance(args.appearance)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.profile is not None:
        profiles = group_options("profile")
        if args.profile not in profiles:
            print(f"error: unknown profile {args.profile!r}; valid profiles: {', '.join(profiles)}", file=sys.stderr)
            return 2
        args.framing = yaml.safe_load((CONF / "profile" / f"{args.profile}.yaml").read_text()).get("framing", "square")
    try:
        renderer = TabletopRenderer(args.resolution, framing=args.framing)
    except (ValueError, RuntimeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    results = {}
    for level in levels:
        results[level] = verify(level, args.scenes, args.seed, renderer, appearance=args.appearance)
        print(json.dumps(results[level]))
    if args.out:
        atomic_write_text(args.out, json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
