"""Which side to look from: how well can the first move's side be told from the start view alone?

    python scripts/experiments/which_side.py --level L3 --scenes 2000 [--resolution 160]

For the scenes of a level where something hidden must be seen (the oracle's target, at the seen rule
of `evaluate.py` in the quick profile's 160 px frames), the side(s) that show it in the fewest moves
(`roep.evaluation.best_first_moves`, what `best_side_share` counts). A side is then guessed from
where the object that matters stands in the start view: the object that is shown and larger than the
query (the occluder, or the hiding place's), or the query itself where it is seen only from too far.
"Where" is its direction across the view (tan of its bearing) and its distance from the camera, the
two things a camera image gives. Rules, each scored as `best_side_share` scores a policy (ties count
as right whichever side is taken):
  always one side     the more often best side, everywhere
  across the view     the best threshold on the direction alone
  place (15-NN)       a 15-nearest-neighbour vote on (direction, distance), leave-one-out
"""
from __future__ import annotations

import argparse

import numpy as np
import pandas as pd

from roep.evaluation import best_first_moves
from roep.modules.policies import SEEN, visibility
from roep.objects import size_rank
from roep.scenes.geometry import camera_pose
from roep.scenes.sampler import SceneSampler


def bearing(obj: tuple) -> tuple[float, float]:
    """An object's (direction across the view, distance) from the start view's camera, on the table plane."""
    position, rotation = camera_pose(0)
    forward = rotation[:2, 0] / np.linalg.norm(rotation[:2, 0])
    offset = np.array(obj[1:3]) - position[:2]
    depth = float(offset @ forward)
    return float(offset @ rotation[:2, 1]) / depth, depth


def cue(query: str, kind: str, objects: tuple, seen) -> tuple:
    """The object whose place should tell the side: the query seen from too far, else the larger shown one."""
    names = [o[0] for o in objects]
    if kind == "two_visible" and query in names:
        return objects[names.index(query)]
    shown = [o for o, row in zip(objects, visibility(query, objects, seen)) if row[0]]
    return min(shown, key=lambda o: size_rank(o[0])) if shown else objects[0]


def scenes(level: str, count: int, seed: int, seen) -> pd.DataFrame:
    sampler, rows = SceneSampler(level, seed=seed), []
    for _ in range(count):
        scene = sampler.sample()
        objects = tuple((o[0], *map(float, o[1:])) for o in scene.objects)
        sides = best_first_moves(scene.query, objects, seen)
        if sides is None:
            continue
        direction, depth = bearing(cue(scene.query, scene.kind, objects, seen))
        rows.append({"kind": scene.kind, "tie": len(sides) == 2, "side": min(sides), "direction": direction,
                     "depth": depth})
    return pd.DataFrame(rows)


def threshold_rule(x: np.ndarray, y: np.ndarray) -> float:
    """The best accuracy of `x > t` (or its opposite) at predicting y, over every t."""
    return max(max(((x > t) == y).mean(), ((x > t) != y).mean()) for t in np.r_[-np.inf, x])


def nearest_neighbour_rule(x: np.ndarray, y: np.ndarray, k: int = 15) -> float:
    x = (x - x.mean(0)) / x.std(0)
    distance = ((x[:, None] - x[None]) ** 2).sum(-1)
    np.fill_diagonal(distance, np.inf)
    votes = y[np.argsort(distance, axis=1)[:, :k]].mean(1)
    return float(((votes > 0.5) == y).mean())


def rules(frame: pd.DataFrame) -> dict:
    one = frame[~frame.tie]
    y = (one.side == one.side.min()).to_numpy() if len(one) else np.zeros(0, bool)
    share = lambda right: (frame.tie.sum() + right * len(one)) / len(frame)  # noqa: E731
    scores = {"scenes": len(frame), "ties": round(frame.tie.mean(), 3)}
    if len(one) > 15:
        scores.update({"always one side": share(max(y.mean(), 1 - y.mean())),
                       "across the view": share(threshold_rule(one.direction.to_numpy(), y)),
                       "place (15-NN)": share(nearest_neighbour_rule(one[["direction", "depth"]].to_numpy(), y))})
    return scores


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--level", default="L3", choices=["L3", "L4"])
    parser.add_argument("--scenes", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=12345)
    parser.add_argument("--resolution", type=int, default=160, help="frame width the seen rule counts pixels in")
    args = parser.parse_args(argv)
    frame = scenes(args.level, args.scenes, args.seed, SEEN.at(args.resolution))
    table = pd.DataFrame({"all": rules(frame), **{k: rules(g) for k, g in frame.groupby("kind")}}).T
    table["scenes"] = table["scenes"].astype(int)
    print(f"{args.level}, {args.scenes} scenes (seed {args.seed}, {args.resolution} px): best_side_share each rule "
          "would reach")
    print(table.to_string(float_format=lambda v: f"{v:.3f}"))


if __name__ == "__main__":
    main()
