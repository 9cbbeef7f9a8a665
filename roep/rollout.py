"""Batches of complete episodes for on-policy training and for evaluation.

REINFORCE needs whole episodes, which a torchrl Collector splits across batches; and an episode that
has stopped needs no more perception. So every batch element runs one episode from reset to stop,
the policy runs only on the elements still playing, and the env renders only those that moved.
"""
from __future__ import annotations

import torch
from tensordict import TensorDict

from roep.env import MAX_MOVES, ROEPEnv
from roep.env.roep_env import STOP

# What the loss needs from every step, besides the episode's outcome.
STEP_KEYS = ("features", "query", "action_mask", "move")


def collect_episodes(env: ROEPEnv, policy, initial_memory: torch.Tensor, keep=()) -> TensorDict:
    """Run one episode in every batch element of `env`.

    The policy runs on the device of `initial_memory` (the agent's); the env stays on the CPU, and
    each step's observation goes to that device in one copy (frames batched; a no-op on the CPU).
    Returns a [B] TensorDict of episodes on that device: `label`, `kind`, `answer`, `reward` (the final
    reward), `moves`, the scene (`query`, `objects`, `poses`, `most_objects`: its level's prior) and `steps`, a [B, MAX_MOVES + 1]
    TensorDict whose `mask` marks real steps and `view` the view each step saw (plus the `keep` keys,
    e.g. pixels).
    """
    b, device = env.batch_size[0], initial_memory.device
    td = env.reset()
    memory = initial_memory
    active = torch.ones(b, dtype=torch.bool)
    steps = []
    outcome = TensorDict(reward=torch.zeros(b), answer=torch.zeros(b, dtype=torch.int64),
                         moves=torch.zeros(b, dtype=torch.int64), batch_size=[b])
    scene = TensorDict(label=td["info", "label"], kind=td["info", "kind"], query=td["query"],
                       objects=td["info", "objects"], poses=td["info", "poses"],
                       most_objects=td["info", "most_objects"], batch_size=[b]).clone()
    for _ in range(MAX_MOVES + 1):
        idx = active.nonzero().squeeze(-1)
        on_device = idx.to(device)
        observation = td[idx].to(device)
        observation.set("memory", memory[on_device])
        with torch.no_grad():
            acted = policy(observation)
        step = TensorDict(mask=active.clone(), view=td["info", "view"].clone(), batch_size=[b]).to(device)
        for key in (*STEP_KEYS, *keep):
            value = acted.get(key)
            full = torch.zeros((b, *value.shape[1:]), dtype=value.dtype, device=value.device)
            full[on_device] = value
            step.set(key, full)
        steps.append(step)
        move = torch.full((b,), STOP, dtype=torch.int64)
        answer = torch.zeros(b, dtype=torch.int64)
        move[idx], answer[idx] = acted["move"].cpu(), acted["answer"].cpu()
        out = env.step(TensorDict(move=move, answer=answer, batch_size=[b]))["next"]
        ended = active & out["done"].squeeze(-1)
        outcome["reward"][ended] = out["reward"].squeeze(-1)[ended]
        outcome["answer"][ended] = answer[ended]
        outcome["moves"][ended] = out["moves"][ended]
        memory = memory.clone()
        memory[on_device] = acted["memory"]
        td = out.exclude("reward", "done", "terminated", "truncated")
        active &= ~ended
        if not active.any():
            break
    # Pad to MAX_MOVES + 1 steps so that batches of episodes concatenate.
    steps += [torch.zeros_like(steps[0]) for _ in range(MAX_MOVES + 1 - len(steps))]
    outcome.update(scene)
    outcome = outcome.to(device)
    outcome.set("steps", torch.stack(steps, dim=1))
    return outcome
