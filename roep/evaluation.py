"""Greedy episodes of a policy: accuracy, mean moves and mean return."""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import torch
from tensordict import TensorDict
from tensordict.nn import InteractionType, set_interaction_type

from roep.env import ROEPEnv
from roep.rollout import collect_episodes
from roep.scenes import LEVELS, check_level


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


def main(argv=None) -> int:
    """Greedy evaluation of a checkpoint on fresh episodes of one level (evaluate.py will do the test sets)."""
    parser = argparse.ArgumentParser(description="python -m roep.evaluation CHECKPOINT --level L1 --episodes 500")
    parser.add_argument("checkpoint")
    parser.add_argument("--level", default="L4", help=f"one of {', '.join(LEVELS)}")
    parser.add_argument("--episodes", type=int, default=500)
    parser.add_argument("--seed", type=int, default=987_654, help="scene seed, far from the training seeds")
    parser.add_argument("--batch", type=int, default=50)
    args = parser.parse_args(argv)
    try:
        check_level(args.level)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if not Path(args.checkpoint).is_file():
        print(f"error: checkpoint {args.checkpoint!r} does not exist", file=sys.stderr)
        return 2
    if args.episodes < 1 or args.batch < 1:
        print(f"error: --episodes and --batch must be >= 1, got {args.episodes} and {args.batch}", file=sys.stderr)
        return 2
    from roep.experiment import load_agent

    agent, state = load_agent(args.checkpoint)
    env = ROEPEnv(args.level, batch_size=args.batch, resolution=state["config"]["profile"]["resolution"],
                  seed=args.seed)
    metrics = evaluate_policy(agent, agent.policy(), env, args.episodes)
    print(json.dumps({"checkpoint": args.checkpoint, "level": args.level, "seed": args.seed,
                      "backbone_weights": state["meta"]["backbone_weights"], **metrics}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
