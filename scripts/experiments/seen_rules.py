"""What other rules of "seen" make of the same test episodes: the reasoning table's verdicts on a
model's own episodes, and the oracle's accuracy and moves with the model's predictor, per rule.

    python scripts/experiments/seen_rules.py CHECKPOINT [CHECKPOINT ...] [--levels L2 L3 L4] [--episodes 2000]
                                             [--rules 40:0.8 20:0.5 10:0.3 40:0.8:0.3]

A rule is seen_pixels:seen_of_largest (evaluate.py's settings; seen_share stays its default), or
with a third number the share of the most an object shows that counts where nothing hides it
(roep.modules.policies.Seen.clear_of_largest). Each
level's fixed test episodes are played once by the checkpoint's own move policy (greedy, its gate)
and once by the oracle under each rule, all sharing frames (roep.evaluation.run_together). Printed
per rule: the table's share of episodes where it says look (`table_looks`), the model's
table_agreement, moves where none is needed and best side share, and the oracle's accuracy and moves.
"""
from __future__ import annotations

import argparse
from dataclasses import replace

import pandas as pd

from roep.checkpoint import load_agent
from roep.evaluation import episode_metrics, query_and_scene, reasoning_metrics, table_says_move
from roep.modules.policies import SEEN, mover

from misses import test_episodes


def rule(text: str) -> tuple:
    """P:F (seen_pixels, seen_of_largest) or P:F:C (and Seen.clear_of_largest)."""
    pixels, of_largest, *clear = text.split(":")
    return int(pixels), float(of_largest), float(clear[0]) if clear else None


def compare(checkpoint: str, levels: list[str], episodes: int, rules: list[tuple]) -> pd.DataFrame:
    agent, state = load_agent(checkpoint)
    profile = state["config"]["profile"]
    seens = [replace(SEEN.at(profile["resolution"]), pixels=p, of_largest=f, clear_of_largest=c) for p, f, c in rules]
    rows = []
    for level in levels:
        policies = [agent.policy()] + [agent.policy(mover("oracle", agent, seen)) for seen in seens]
        own, *oracles = test_episodes(agent, profile, level, episodes, policies, desc=checkpoint)
        mine = episode_metrics(own)
        for (pixels, of_largest, clear), seen, oracle in zip(rules, seens, oracles):
            looks = sum(table_says_move(*query_and_scene(own, i), seen) for i in range(len(own))) / len(own)
            by_oracle = episode_metrics(oracle)
            rows.append({"level": level, "seen_pixels": pixels, "seen_of_largest": of_largest, "clear_of_largest": clear,
                         "accuracy": mine["accuracy"], "moves": mine["moves"], "table_looks": looks,
                         **{k: v for k, v in reasoning_metrics(own, seen).items() if not k.startswith("episodes")},
                         "oracle_accuracy": by_oracle["accuracy"], "oracle_moves": by_oracle["moves"]})
    return pd.DataFrame(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+")
    parser.add_argument("--levels", nargs="+", default=["L2", "L3", "L4"])
    parser.add_argument("--episodes", type=int, default=2000)
    parser.add_argument("--rules", nargs="+", type=rule, default=[(40, 0.8, None), (20, 0.5, None), (10, 0.3, None)])
    args = parser.parse_args()
    for checkpoint in args.checkpoints:
        print(f"\n{checkpoint}")
        print(compare(checkpoint, args.levels, args.episodes, args.rules).round(3).to_string(index=False))


if __name__ == "__main__":
    main()
