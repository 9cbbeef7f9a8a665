"""Where the tally's excess fires: how often a played episode's memory ends with a count of other objects
named above EXCESS_FROM (two besides the queried one, which proves it absent), by whether the query is
there, and how those episodes are answered.

    python scripts/experiments/excess_fires.py CHECKPOINT [CHECKPOINT ...] [--level L3] [--episodes 2000] [--stop-when-sure C] [--policy P]

The same test episodes as evaluate.py, played greedily by each checkpoint's move policy (its own gate
unless --stop-when-sure gives one; --policy: another mover). For a detect_tally model with or without
perception.tally_excess, since the count is there either way: a count above EXCESS_FROM where the
query is present is a false proof of absence, which the excess's weight turns into a sure "no".
"""
from __future__ import annotations

import pandas as pd

from misses import episode_arguments, test_episodes
from roep.checkpoint import load_agent
from roep.modules.agent import EXCESS_FROM
from roep.modules.policies import SEEN, mover


def fires(checkpoint: str, level: str, episodes: int, stop_when_sure: float | None, policy: str) -> pd.DataFrame:
    agent, state = load_agent(checkpoint, stop_when_sure=stop_when_sure)
    if state["config"]["perception"]["fusion"] != "detect_tally":
        raise SystemExit(f"error: {checkpoint}: perception.fusion={state['config']['perception']['fusion']} "
                         "has no tally; valid: detect_tally")
    seen = SEEN.at(state["config"]["profile"]["resolution"])
    played, = test_episodes(agent, state["config"]["profile"], level, episodes,
                            [agent.policy(mover(policy, agent, seen))], desc=checkpoint, keep=("memory",))
    last = played["moves"].long()  # the step the episode stopped at
    count = played["steps", "memory"][range(len(played)), last, -1]  # the highest count so far, at the end
    return pd.DataFrame({"checkpoint": checkpoint, "query": ["present" if y else "absent" for y in played["label"].bool().tolist()],
                         "fires": (count > EXCESS_FROM).tolist(), "count": count.tolist(),
                         "right": (played["answer"] == played["label"].long()).tolist(), "moves": last.tolist()})


def main() -> None:
    args = episode_arguments(__doc__.splitlines()[0], "L3", 2000).parse_args()
    frame = pd.concat([fires(c, args.level, args.episodes, args.stop_when_sure, args.policy) for c in args.checkpoints])
    pd.set_option("display.width", 200)
    print(f"\n{args.level}: the count at the end of each episode, above {EXCESS_FROM} or not")
    print(frame.groupby(["checkpoint", "query", "fires"]).agg(
        episodes=("right", "size"), accuracy=("right", "mean"), moves=("moves", "mean"), count=("count", "mean"),
    ).round(3).to_string())


if __name__ == "__main__":
    main()
