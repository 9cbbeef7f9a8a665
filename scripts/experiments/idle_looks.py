"""Where the reasoning table says no look is needed: what the start view holds, how often the final
model moves there, and whether its moves pay for its own predictor.

    python scripts/experiments/idle_looks.py CHECKPOINT [CHECKPOINT ...] [--level L4] [--episodes 2000] [--stop-when-sure C] [--policy P]

The same test episodes as evaluate.py, played twice with the same predictor and the same frames: by
the checkpoint's move policy (its own gate unless --stop-when-sure gives one; --policy: another
mover) and passively (answer from the start view).
For each episode where the table (`table_says_move`, at evaluate.py's seen rule) says answer now,
by the query's category and what the start view holds (with both objects seen, their categories): the share where the policy moved, its moves,
its accuracy, and the passive accuracy on the same episodes (over all of them, and over those where
it moved). The table assumes perfect perception; where the passive accuracy is lower, a look the
table calls unneeded pays for this predictor. Printed per checkpoint and over all of them, with how
sure the predictor is of its answer after the start view (its probability; `sure`: the share above
the checkpoint's gate, where the gate stops) and, for a counting head (detect_count, detect_tally),
how many other objects the start view names.
"""
from __future__ import annotations

import pandas as pd

from misses import episode_arguments, test_episodes
from roep.checkpoint import load_agent
from roep.env.roep_env import STOP
from roep.evaluation import query_and_scene, table_says_move
from roep.modules.policies import SEEN, mover, visibility
from roep.objects.catalog import CATEGORIES, size_rank


def start_view(query: str, scene: tuple, seen) -> str:
    """What the start view holds, as the table reads it."""
    if query in [o[0] for o in scene]:
        return "present"
    if len(scene) == 1:
        return "absent, one object"
    shown = [o[0] for o, row in zip(scene, visibility(query, scene, seen)) if row[0]]
    if len(shown) < 2:
        return f"absent, two objects, {len(shown)} seen"
    return "absent, both seen: " + " + ".join(sorted((CATEGORIES[size_rank(name)] for name in shown), key=CATEGORIES.index))


def idle_episodes(checkpoint: str, level: str, episodes: int, stop_when_sure: float | None,
                  policy: str = "learned") -> pd.DataFrame:
    agent, state = load_agent(checkpoint, stop_when_sure=stop_when_sure)
    profile = state["config"]["profile"]
    seen = SEEN.at(profile["resolution"])
    played, passive = test_episodes(agent, profile, level, episodes, [agent.policy(mover(policy, agent, seen)),
                                                                      agent.policy(mover("passive", agent))],
                                    desc=checkpoint, keep=("answer_logits", "visual"))
    start_belief = passive["steps", "answer_logits"][:, 0].softmax(-1).max(-1).values
    counts = getattr(agent.head.module, "count", False)
    gate = agent.stop_when_sure  # the checkpoint's, or --stop-when-sure
    rows = []
    for i in range(len(played)):
        query, scene = query_and_scene(played, i)
        if table_says_move(query, scene, seen):
            continue
        rows.append({"checkpoint": checkpoint, "start view": start_view(query, scene, seen),
                     "query": CATEGORIES[size_rank(query)],
                     "moved": int(played["steps", "move"][i, 0]) != STOP, "moves": int(played["moves"][i]),
                     "right": bool(played["answer"][i] == played["label"][i].long()),
                     "right_passive": bool(passive["answer"][i] == passive["label"][i].long()),
                     "belief": float(start_belief[i]), "sure": bool(start_belief[i] > gate),
                     "count": float(passive["steps", "visual"][i, 0, -1]) if counts else float("nan")})
    return pd.DataFrame(rows)


def main() -> None:
    args = episode_arguments(__doc__.splitlines()[0], "L4", 2000).parse_args()
    frame = pd.concat([idle_episodes(c, args.level, args.episodes, args.stop_when_sure, args.policy) for c in args.checkpoints])
    pd.set_option("display.width", 200)
    print(f"\n{args.level}: episodes where the table says no look is needed")
    print(frame.groupby("checkpoint").agg(episodes=("moved", "size"), moved=("moved", "sum"), accuracy=("right", "mean"),
                                          passive_accuracy=("right_passive", "mean")).round(4).to_string())
    keys = ["start view", "query"]
    table = frame.groupby(keys).agg(episodes=("moved", "size"), moved=("moved", "mean"), moves=("moves", "mean"),
                                    accuracy=("right", "mean"), passive_accuracy=("right_passive", "mean"),
                                    belief=("belief", "mean"), sure=("sure", "mean"), count=("count", "mean"))
    where_moved = frame[frame["moved"]].groupby(keys).agg(moved_in=("moved", "size"), accuracy_moved=("right", "mean"),
                                                          passive_accuracy_moved=("right_passive", "mean"))
    print(f"\nall {len(args.checkpoints)} checkpoints together:")
    print(table.join(where_moved).round(3).to_string())


if __name__ == "__main__":
    main()
