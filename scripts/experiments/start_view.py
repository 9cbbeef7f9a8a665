"""What a model makes of the start view of scenes you place: its belief, and what its head names.

    python scripts/experiments/start_view.py CHECKPOINT [CHECKPOINT ...]
        [--case QUERY NAME:X,Y[,YAW] [NAME:X,Y[,YAW]] ...]

Each case is a query and one or two objects, as `roep.watch --query ... --scene ...` takes them
(default: session 30's marble, dice and bolt beside a cracker box or a pitcher). Per checkpoint and
case it prints the probability that the queried object is there after the start view (what
`roep.watch` prints at step 0), and, for a head that reads the pretraining classifier, the
queried object's inventory entry, the catalogue objects it names most, and for a counting head
(detect_count, detect_tally) how many other objects it counts.
"""
from __future__ import annotations

import argparse

from roep.checkpoint import load_agent
from roep.env import camera_settings
from roep.objects.catalog import NAMES
from roep.scenes import Scene
from roep.watch import custom_scene, play, steps_of

CASES = [["marble", "cracker_box:0.05,0.0,1.57", "marble:-0.1,0.0"],
         ["marble", "cracker_box:0.05,0.0,1.57"],
         ["dice", "cracker_box:0.05,0.0,1.57", "dice:-0.1,0.0"],
         ["bolt", "cracker_box:0.05,0.0,1.57"],
         ["marble", "pitcher:0.05,0.0", "marble:-0.1,0.0"]]
TOP = 3  # inventory entries printed


def start_view(agent, camera: dict, scene: Scene) -> dict:
    episode = play(agent, camera, scene, keep=("visual",))
    visual = episode["steps", "visual"][0, 0]
    row = {"p(there)": steps_of(episode)[0]["p_present"]}
    head = agent.head.module
    if getattr(head, "inventory", False):
        end = head.out_dim - head.count  # a counting head's last number follows the inventory
        inventory = visual[end - len(NAMES):end].tolist()
        row["query's entry"] = inventory[NAMES.index(scene.query)]
        row["named most"] = ", ".join(f"{n} {v:.2f}" for v, n in sorted(zip(inventory, NAMES), reverse=True)[:TOP])
        if head.count:
            row["count"] = float(visual[-1])
    return row


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("checkpoints", nargs="+")
    parser.add_argument("--case", nargs="+", action="append", metavar="QUERY NAME:X,Y",
                        help="a query, then one or two objects (as roep.watch --scene takes them)")
    args = parser.parse_args(argv)
    scenes = []  # every case built and checked before a model is loaded
    for query, *objects in args.case or CASES:
        if query not in NAMES:
            parser.error(f"--case: unknown query {query!r}; valid objects: {', '.join(NAMES)}")
        try:
            scenes.append((" + ".join(objects), custom_scene(objects, query)))
        except ValueError as error:
            parser.error(f"--case {query} {' '.join(objects)}: {error}")
    for checkpoint in args.checkpoints:
        agent, state = load_agent(checkpoint)
        camera = camera_settings(state["config"]["profile"])
        for placed, scene in scenes:
            row = start_view(agent, camera, scene)
            figures = "  ".join(f"{k} {v:.3f}" if isinstance(v, float) else f"{k}: {v}" for k, v in row.items())
            print(f"{checkpoint}  {scene.query}? on {placed}:  {figures}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
