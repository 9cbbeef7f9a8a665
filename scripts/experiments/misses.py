"""Where a model's wrong answers come from: each test episode by what the move policy did.

    python scripts/experiments/misses.py CHECKPOINT [CHECKPOINT ...] [--level L3] [--episodes 1000] [--stop-when-sure C]
                                         [--policy oracle] [--by-query]

The same test episodes as evaluate.py (the level's fixed test seed, greedy moves and answers; the
checkpoint's own gate unless --stop-when-sure gives one, 1.0: never; --policy plays another mover
with the checkpoint's predictor, e.g. oracle: does the predictor use the views the table asks for). Each
episode falls in one row, by the reasoning table (`table_says_move`, at evaluate.py's seen rule for the
checkpoint's frames) and what the policy did:
  no look needed, stopped     the table says answer now, and the policy did
  no look needed, moved       ... and it moved anyway (the moves where none is needed)
  look needed, stopped        the table says move, the policy answered from the start view
  look needed, best side      its first move went to a side that shows the hidden place soonest
  look needed, other side     ... to the other side
and, for present queries, whether the episode ever showed the queried object (its most pixels in one
view: 0, 1-29, 30+). Printed: episodes, accuracy and the share of all wrong answers in each row.
With --by-query, also each queried object's accuracy and moves, present and absent, worst first:
the category cells do not say which object a seed misses most (session 30).
"""
from __future__ import annotations

import argparse

import pandas as pd
import torch

from roep.checkpoint import load_agent
from roep.choices import POLICIES
from roep.env import ROEPEnv, camera_settings
from roep.env.roep_env import STOP
from roep.env.workers import make_renderer
from roep.evaluation import SEEN_PIXELS, Player, SharedViews, best_first_moves, query_and_scene, run_together, table_says_move
from roep.modules.policies import SEEN, mover
from roep.scenes.testsets import seed_of_test_set


def test_episodes(agent, profile: dict, level: str, episodes: int, policies=None, desc: str = "", keep=()) -> list:
    """The first `episodes` episodes of the level's test set, played greedily by each of `policies`
    (default: the agent's own move policy) in the checkpoint's frames; several share each batch's
    frames and backbone features (roep.evaluation.run_together)."""
    policies = policies or [agent.policy()]
    renderer = make_renderer(**camera_settings(profile))
    shared = SharedViews(renderer) if len(policies) > 1 else None
    players = [Player(agent, policy, ROEPEnv(level, batch_size=100, seed=seed_of_test_set(level),
                                             renderer=shared or renderer, **camera_settings(profile)))
               for policy in policies]
    return [played for played, _ in run_together(players, episodes, f"{level} {desc}", keep, shared)]


def episode_arguments(description: str, level: str, episodes: int, moves: bool = True) -> argparse.ArgumentParser:
    """The command line of a script that plays test episodes of checkpoints; with `moves`, also how
    they move (the gate, the mover), for a script that does not play them passively."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("checkpoints", nargs="+")
    parser.add_argument("--level", default=level)
    parser.add_argument("--episodes", type=int, default=episodes)
    if moves:
        parser.add_argument("--stop-when-sure", type=float, default=None, help="the gate (default: the checkpoint's)")
        parser.add_argument("--policy", default="learned", choices=POLICIES,
                            help="the mover, with the checkpoint's predictor (default: its own move policy)")
    return parser


def classify(checkpoint: str, level: str, episodes: int, stop_when_sure: float | None = None,
             policy: str = "learned") -> pd.DataFrame:
    agent, state = load_agent(checkpoint, stop_when_sure=stop_when_sure)
    profile = state["config"]["profile"]
    seen = SEEN.at(profile["resolution"])
    played, = test_episodes(agent, profile, level, episodes, [agent.policy(mover(policy, agent, seen))],
                            desc=checkpoint, keep=(SEEN_PIXELS[1:],))
    pixels = torch.where(played["steps", "mask"], played[SEEN_PIXELS], -1).max(1).values
    rows = []
    for i in range(len(played)):
        query, scene = query_and_scene(played, i)
        first = int(played["steps", "move"][i, 0])
        if not table_says_move(query, scene, seen):
            did = "no look needed, " + ("stopped" if first == STOP else "moved")
        elif first == STOP:
            did = "look needed, stopped"
        else:
            did = "look needed, " + ("best side" if first in best_first_moves(query, scene, seen) else "other side")
        present = bool(played["label"][i])
        shown = "absent" if not present else ("0 px" if pixels[i] == 0 else "1-29 px" if pixels[i] < 30 else "30+ px")
        rows.append({"did": did, "query": shown, "name": query, "present": present, "moves": int(played["moves"][i]),
                     "right": bool(played["answer"][i] == played["label"][i].long())})
    return pd.DataFrame(rows)


def main() -> None:
    parser = episode_arguments(__doc__.splitlines()[0], "L3", 1000)
    parser.add_argument("--by-query", action="store_true", help="also each queried object's accuracy, present and absent")
    args = parser.parse_args()
    for checkpoint in args.checkpoints:
        frame = classify(checkpoint, args.level, args.episodes, args.stop_when_sure, args.policy)
        wrong = (~frame["right"]).sum()
        table = frame.groupby(["did", "query"]).agg(episodes=("right", "size"), accuracy=("right", "mean"),
                                                    moves=("moves", "mean"))
        table["share_of_wrong"] = frame[~frame["right"]].groupby(["did", "query"]).size().reindex(table.index,
                                                                                                 fill_value=0) / max(wrong, 1)
        print(f"\n{checkpoint} on {args.level} ({args.policy} moves): {len(frame)} episodes, accuracy {frame['right'].mean():.3f}, "
              f"moves {frame['moves'].mean():.2f}")
        print(table.round(3).to_string())
        if args.by_query:
            by_query = frame.groupby(["name", "present"]).agg(episodes=("right", "size"), accuracy=("right", "mean"),
                                                              moves=("moves", "mean"))
            print(by_query.sort_values("accuracy").round(3).to_string())


if __name__ == "__main__":
    main()
