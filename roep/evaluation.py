"""Greedy episodes of a policy: accuracy, mean moves and mean return."""
from __future__ import annotations

import math

import torch
from tensordict import TensorDict
from tensordict.nn import InteractionType, set_interaction_type

from roep.env import ROEPEnv
from roep.rollout import collect_episodes


def episode_metrics(episodes: TensorDict) -> dict[str, float]:
    correct = (episodes["answer"] == episodes["label"].long()).float()
    return {"accuracy": correct.mean().item(), "moves": episodes["moves"].float().mean().item(),
            "return": episodes["reward"].mean().item(), "episodes": len(correct)}


def evaluate_policy(agent, policy, env: ROEPEnv, episodes: int) -> dict[str, float]:
    """Run `episodes` greedy episodes (argmax moves) with the agent in eval mode."""
    was_training = agent.training
    agent.eval()
    batches = []
    with set_interaction_type(InteractionType.DETERMINISTIC):
        for _ in range(math.ceil(episodes / env.batch_size[0])):
            batches.append(collect_episodes(env, policy, agent.initial_memory(env.batch_size[0])).exclude("steps"))
    agent.train(was_training)
    return episode_metrics(torch.cat(batches)[:episodes])
