"""Does the start view's inventory name both objects where two are in view and the query is absent?

    python scripts/experiments/inventory_probe.py CHECKPOINT [CHECKPOINT ...] [--level L4] [--episodes 2000]

For a head that reads the pretraining classifier (fusion=detect_inventory, detect_count, detect_tally),
the visual vector v_0 ends with the inventory (then the count of detect_count and detect_tally):
for each catalogue object the classifier's highest probability in any cell of the start view. On
the level's test episodes played passively (the answer from the start view, the same episodes as evaluate.py), where the
query is absent and the table sees both objects from the start, it prints by the two objects'
categories and the query's: how often the inventory names both objects (each above 0.5), how often
it names the absent query (a false sighting), and the passive accuracy in each case. Wrong answers
with both objects named and the query not named are the predictor not using the rule that a scene
holds two objects at most; the others are perception. For a counting head it also prints the
spread of its number by how many other objects the scene holds and the table sees.
"""
from __future__ import annotations

import pandas as pd

from misses import episode_arguments, test_episodes
from roep.checkpoint import load_agent
from roep.evaluation import query_and_scene
from roep.modules.policies import SEEN, mover, visibility
from roep.objects.catalog import CATEGORIES, NAMES, size_rank

NAMED = 0.5  # an inventory entry above this names the object


def start_inventories(checkpoint: str, level: str, episodes: int) -> pd.DataFrame:
    agent, state = load_agent(checkpoint)
    head = agent.head.module
    if not getattr(head, "inventory", False):
        raise SystemExit(f"{checkpoint}: its head has no inventory (perception.fusion=detect_inventory, detect_count or detect_tally)")
    profile = state["config"]["profile"]
    seen = SEEN.at(profile["resolution"])
    played, = test_episodes(agent, profile, level, episodes, [agent.policy(mover("passive", agent))],
                            desc=checkpoint, keep=("visual",))
    end = head.out_dim - head.count  # detect_count's last number follows the inventory
    inventory = played["steps", "visual"][:, 0, end - len(NAMES):end]
    rows, counts = [], []
    for i in range(len(played)):
        query, scene = query_and_scene(played, i)
        names = [o[0] for o in scene]
        sights = visibility(query, scene, seen)[:len(scene)]  # the scene's objects (not the hidden probe)
        if head.count:  # what detect_count's number says, by the other objects on the table and seen
            counts.append({"other objects": sum(n != query for n in names),
                           "seen": sum(n != query and row[0] for n, row in zip(names, sights)),
                           "count": float(played["steps", "visual"][i, 0, -1])})
        if query in names or len(scene) < 2:
            continue
        if not all(row[0] for row in sights):
            continue  # the table does not see both from the start
        held = [float(inventory[i, NAMES.index(n)]) for n in names]
        others = [float(inventory[i, k]) for k, n in enumerate(NAMES) if n not in names and n != query]
        rows.append({"checkpoint": checkpoint,
                     "in view": " + ".join(sorted((CATEGORIES[size_rank(n)] for n in names), key=CATEGORIES.index)),
                     "query": CATEGORIES[size_rank(query)],
                     "both named": min(held) > NAMED, "query named": float(inventory[i, NAMES.index(query)]) > NAMED,
                     "a third named": max(others) > NAMED, "weaker of the two": min(held),
                     "right": bool(played["answer"][i] == played["label"][i].long())})
    if counts:
        print(f"\n{checkpoint}: detect_count's number at the start, by the other objects on the table and seen")
        print(pd.DataFrame(counts).groupby(["other objects", "seen"])["count"].describe(percentiles=[0.1, 0.9])
              .round(3).to_string())
    return pd.DataFrame(rows)


def main() -> None:
    args = episode_arguments(__doc__.splitlines()[0], "L4", 2000, moves=False).parse_args()
    frame = pd.concat([start_inventories(c, args.level, args.episodes) for c in args.checkpoints])
    pd.set_option("display.width", 200)
    keys = ["in view", "query"]
    print(f"\n{args.level}, query absent, both objects seen from the start, {len(args.checkpoints)} checkpoints together:")
    print(frame.groupby(keys).agg(episodes=("right", "size"), passive_accuracy=("right", "mean"),
                                  both_named=("both named", "mean"), query_named=("query named", "mean"),
                                  third_named=("a third named", "mean"),
                                  weaker_median=("weaker of the two", "median")).round(3).to_string())
    cases = frame.assign(case=frame["both named"].map({True: "both named", False: "one unnamed"})
                         + frame["query named"].map({True: ", query named", False: ""}))
    print("\nby what the inventory names:")
    print(cases.groupby(keys + ["case"]).agg(episodes=("right", "size"),
                                             passive_accuracy=("right", "mean")).round(3).to_string())
    print("\nall:")
    print(cases.groupby("case").agg(episodes=("right", "size"), passive_accuracy=("right", "mean"),
                                    wrong=("right", lambda r: int((~r).sum()))).round(3).to_string())


if __name__ == "__main__":
    main()
