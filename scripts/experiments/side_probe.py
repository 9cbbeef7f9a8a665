"""Does a model's memory after the start view say which side to look from? A linear probe.

    python scripts/experiments/side_probe.py CHECKPOINT [CHECKPOINT ...] [--level L3] [--episodes 1500]

Each model sees the start view of the same test episodes (the level's fixed test seed). Where the
oracle's target has one best side (`best_first_moves`, at the checkpoint's seen rule), a logistic
regression reads that side from the memory m_0 the move policy reads (and from the visual vector
v_0 the memory is made from), trained on 70% of those episodes and scored on the rest. Printed as
`best_side_share` would count it (ties right either way), beside what the model's own first moves
get on the same episodes, and the move policy's mean start probabilities of circling left and right
where left is best and where right is best (a policy that ignores the side gives the same pair in
both groups; the further apart the groups, the more the side decides). Compare with
a threshold on where the object that matters stands (scripts/experiments/which_side.py): the
information is in the memory when the probe is near that bound, and then what is missing is
learning to use it.

Below the table, the same for whether to look at all: the share of the episodes whose first action
(move or stop) agrees with the reasoning table (`table_agreement`), beside a linear probe of the move
policy's input at the start (m_0 beside v_0) for "the table says move", of the part of it the move
policy reads (without detect_tally's count, which only the predictor reads), and of the same with the
inventory of the start view added where the model's head reads the pretraining classifier (for each
catalogue object its highest probability in any cell, what fusion=detect_inventory adds to v_t).
"""
from __future__ import annotations

import argparse

import numpy as np
import torch
from tensordict.nn import InteractionType, set_interaction_type

from roep.checkpoint import load_agent
from roep.env import ROEPEnv, camera_settings
from roep.env.roep_env import CIRCLE_LEFT, CIRCLE_RIGHT, STOP
from roep.env.workers import make_renderer
from roep.evaluation import best_first_moves, query_and_scene
from roep.losses import ROEPLoss
from roep.modules.policies import SEEN
from roep.rollout import collect_episodes
from roep.scenes.testsets import seed_of_test_set

PROBE_STEPS, PROBE_LR, PROBE_DECAY = 500, 0.05, 1e-3


def policy_reads(agent, memory: torch.Tensor, visual: torch.Tensor) -> torch.Tensor:
    """The part of (m_0, v_0) the move policy reads: its Detached widths leave detect_tally's count out."""
    given = {"memory": memory, "visual": visual}
    widths = agent.actor[0].module.widths
    return torch.cat([given[key][..., :width] for key, width in zip(agent.move_keys, widths) if key in given], -1)


def start_memories(checkpoint: str, level: str, episodes: int, batch: int = 100):
    """m_0 and v_0 of each test episode, the move policy's probabilities there, the model's own first move,
    the best first sides (None: no look needed), the start view's inventory (None without the classifier)
    and what the move policy reads of (m_0, v_0)."""
    agent, state = load_agent(checkpoint)
    agent.eval()
    profile = state["config"]["profile"]
    seen = SEEN.at(profile["resolution"])
    env = ROEPEnv(level, batch_size=batch, seed=seed_of_test_set(level), query_pixels=False,
                  renderer=make_renderer(**camera_settings(profile)), **camera_settings(profile))
    memories, visuals, probabilities, first, sides, inventories, reads = [], [], [], [], [], [], []
    head = agent.head.module
    named = getattr(head, "named", False)  # a head that reads the pretraining classifier
    for _ in range(episodes // batch):
        with set_interaction_type(InteractionType.DETERMINISTIC):  # as evaluate.py acts
            played = collect_episodes(env, agent.policy(), agent.initial_memory(batch))
        with torch.no_grad():
            loss = ROEPLoss(agent)
            states = loss.states(played["steps"])[:, 0]
            memories.append(states["memory"])
            visuals.append(states["visual"])
            reads.append(policy_reads(agent, states["memory"], states["visual"]))
            probabilities.append(torch.softmax(loss.move_logits(states), -1))
            if named:
                inventories.append(head.named_inventory(head.named_logp(played["steps", "features"][:, 0])))
        first += played["steps", "move"][:, 0].tolist()
        sides += [best_first_moves(*query_and_scene(played, i), seen) for i in range(batch)]
    return (torch.cat(memories), torch.cat(visuals), torch.cat(probabilities), first, sides,
            torch.cat(inventories) if named else None, torch.cat(reads))


def probe(x: torch.Tensor, y: torch.Tensor, seed: int = 0) -> float:
    """Held-out accuracy of a logistic regression (standardised inputs, L2 decay) from x to y."""
    order = torch.randperm(len(y), generator=torch.Generator().manual_seed(seed))
    cut = int(0.7 * len(y))
    train, test = order[:cut], order[cut:]
    mean, std = x[train].mean(0), x[train].std(0) + 1e-6
    x = (x - mean) / std
    model = torch.nn.Linear(x.shape[1], 1)
    optimiser = torch.optim.Adam(model.parameters(), lr=PROBE_LR, weight_decay=PROBE_DECAY)
    for _ in range(PROBE_STEPS):
        optimiser.zero_grad()
        torch.nn.functional.binary_cross_entropy_with_logits(model(x[train]).squeeze(-1), y[train]).backward()
        optimiser.step()
    with torch.no_grad():
        return float(((model(x[test]).squeeze(-1) > 0) == (y[test] > 0.5)).float().mean())


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+")
    parser.add_argument("--level", default="L3", choices=["L3", "L4"])
    parser.add_argument("--episodes", type=int, default=1500)
    args = parser.parse_args(argv)
    print(f"| model | {args.level} episodes that need a look | both sides equal | its own first moves: best side "
          "| linear probe of m_0 -> best side | of v_0 | left best: p(left) / p(right) | right best: p(left) / p(right) |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    looks = []
    for checkpoint in args.checkpoints:
        memory, visual, probabilities, first, sides, inventory, reads = start_memories(checkpoint, args.level, args.episodes)
        need = [i for i, s in enumerate(sides) if s is not None]
        ties = sum(len(sides[i]) == 2 for i in need)
        one = [i for i in need if len(sides[i]) == 1]
        side = min(min(sides[i]) for i in one)  # the probe's positive class: one of the two sides
        y = torch.tensor([float(min(sides[i]) == side) for i in one])
        share = {name: (ties + probe(x[one], y) * len(one)) / len(need) for name, x in (("m", memory), ("v", visual))}
        moved = [i for i in need if first[i] != STOP]
        own = np.mean([first[i] in sides[i] for i in moved]) if moved else float("nan")
        start = {}  # best side -> "mean p(left) / mean p(right) of n"
        for best in (CIRCLE_LEFT, CIRCLE_RIGHT):
            group = [i for i in one if sides[i] == {best}]
            left, right = (probabilities[group, move].mean().item() for move in (CIRCLE_LEFT, CIRCLE_RIGHT))
            start[best] = f"{left:.2f} / {right:.2f} of {len(group)}"
        print(f"| {checkpoint} | {len(need)} | {ties / len(need):.2f} | {own:.2f} of {len(moved)} moving "
              f"| {share['m']:.2f} | {share['v']:.2f} | {start[CIRCLE_LEFT]} | {start[CIRCLE_RIGHT]} |")
        needed = torch.tensor([float(s is not None) for s in sides])
        agree = np.mean([(first[i] != STOP) == bool(needed[i]) for i in range(len(first))])
        start = torch.cat([memory, visual], -1)
        with_inventory = "-" if inventory is None else f"{probe(torch.cat([start, inventory], -1), needed):.3f}"
        looks.append(f"| {checkpoint} | {needed.mean():.2f} | {agree:.3f} | {probe(start, needed):.3f} "
                     f"| {probe(reads, needed):.3f} | {with_inventory} |")
    print(f"\n| model | {args.level} episodes that need a look | its own first actions agree with the table "
          "| linear probe of (m_0, v_0) -> look needed | of what its move policy reads of them | of (m_0, v_0, inventory) |")
    print("| --- | --- | --- | --- | --- | --- |")
    print("\n".join(looks))


if __name__ == "__main__":
    main()
