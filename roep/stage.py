"""The stage loop: drive a learner over a stage's episodes, logging and checkpointing between updates.

    train_stage(cfg, config, name, stage, out, init, renderer, device, workers) -> results

Files under out/ (one stage of a run):
    checkpoints/episodes_<n>.pt   model, learner state (optimiser, replay), RNG states and counters (the last K kept;
                                  none once the stage is finished, with prune_checkpoints=true)
    final.pt                      the same at the end of the stage, without the replay
    results.json                  what the stage did and reached
    <logger files>                scalars every profile.log_every episodes
"""
from __future__ import annotations

import json
import logging
import random
import time
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig
from tensordict import TensorDict
from tqdm import tqdm

from roep.bookkeeping import make_logger, resume_point, save_stage, stage_meta, stage_seed, truncate_scalars
from roep.checkpoint import MOVE_POLICY_PARTS, checkpoints_newest_first, read_checkpoint, set_rng_state
from roep.env import ROEPEnv, camera_settings
from roep.errors import CheckpointError
from roep.metrics import episode_metrics, first_move_agreement
from roep.io import atomic_write_text
from roep.learner import LEARNERS, Learner
from roep.modules import Agent
from roep.modules.policies import SEEN
from roep.scenes.testsets import holdout_pairs

log = logging.getLogger(__name__)


def build_agent(cfg, device) -> Agent:
    """The agent of the config's perception group, acting by its acting group."""
    p, acting = cfg.perception, cfg.acting
    agent = Agent(weights=p.weights, input_size=p.input_size, dropout=p.dropout, fusion=p.fusion, autocast=p.autocast,
                  move_input=p.move_input, greedy_moves=acting.greedy_moves, stop_when_sure=acting.stop_when_sure,
                  stop_when_sure_from=acting.stop_when_sure_from, stop_when_named=acting.stop_when_named)
    return agent.to(device)


def build_learner(cfg, agent: Agent, stage: DictConfig, meta: dict) -> Learner:
    """The stage's learning rule (learner.name, roep.learner.LEARNERS)."""
    return LEARNERS[cfg.learner.name](agent, stage, cfg.profile, cfg.learner, cfg.policy.name, meta)


def load_start(agent: Agent, init: Path, name: str, fresh_actor: bool) -> None:
    """Start `agent` from the model in `init`; a stage whose move policy starts afresh drops it."""
    model = read_checkpoint(init)["model"]
    if fresh_actor:  # re-initialised below, so it may read another input (perception.move_input)
        model = {k: v for k, v in model.items() if not k.startswith(MOVE_POLICY_PARTS)}
    missing, unexpected = agent.load_state_dict(model, strict=not fresh_actor)
    if unexpected or any(not k.startswith(MOVE_POLICY_PARTS) for k in missing):
        raise CheckpointError(f"init_from={init}: its model does not fit this run's (missing "
                              f"{missing}, unexpected {unexpected})")
    log.info("%s: starting from %s", name, init)
    if fresh_actor:
        agent.reset_move_policy()
        log.info("%s: the move policy and its baseline start afresh (learner.fresh_actor_stages)", name)


def restore(resumed: dict, agent: Agent, learner: Learner, env: ROEPEnv, progress: dict) -> None:
    """Continue a stage from its checkpoint `resumed`."""
    agent.load_state_dict(resumed["model"])
    learner.load_state_dict(resumed)
    set_rng_state(env.sampler.rng, resumed["rng"], env.sampler.looks)
    progress.update(resumed["progress"])
    progress["window"] = [TensorDict(w, batch_size=[len(w["label"])]) for w in progress["window"]]


def window_metrics(progress: dict, learner: Learner, level: str, resolution: int, started: float) -> dict:
    """The logged figures of the own-policy episodes since the last log."""
    window = torch.cat(progress["window"])
    metrics = episode_metrics(window)
    if level in ("L3", "L4"):  # where a move can be needed
        metrics["table_agreement"] = first_move_agreement(window, SEEN.at(resolution))
    metrics.update({k: v.item() for k, v in learner.losses.items()},
                   episodes_per_second=progress["episodes"] / (time.time() - started))
    return metrics


def train_stage(cfg, config: dict, name: str, stage: DictConfig, out: Path, init: Path | None, renderer,
                device, workers: int) -> dict:
    """Set up the stage (seeds, env, agent, learner; resume or start from `init`), then drive the
    learner to the stage's episode count, logging and checkpointing between its updates."""
    profile = cfg.profile
    seed = stage_seed(cfg.seed, name)
    torch.manual_seed(seed)
    np.random.seed(seed)
    random.seed(seed)
    env = ROEPEnv(stage.level, batch_size=profile.parallel_episodes, seed=seed,
                  holdout_pairs=holdout_pairs(cfg.holdout, cfg.seed), renderer=renderer, query_pixels=False,
                  appearance=cfg.env.appearance, rehearse=stage.get("rehearse"),
                  rehearse_share=float(stage.get("rehearse_share", 0.0)), **camera_settings(profile))
    agent = build_agent(cfg, device)
    meta = stage_meta(cfg, name, stage, agent, init, device, workers)
    learner = build_learner(cfg, agent, stage, meta)
    progress = {"episodes": 0, "explored": 0, "taught": 0, "updates": 0, "seconds": 0.0, "next_log": profile.log_every,
                "next_ckpt": profile.checkpoint_every, "window": [], "last": None}
    resumed = resume_point(out, config) if cfg.resume else None
    if resumed is not None:
        restore(resumed, agent, learner, env, progress)
        truncate_scalars(out / "logs", progress["episodes"])
    elif init is not None:
        load_start(agent, init, name, name in cfg.learner.fresh_actor_stages)
    logger = make_logger(cfg.logger.backend, out)
    start = time.time() - progress["seconds"]
    bar = tqdm(total=stage.episodes, initial=progress["episodes"], desc=f"{cfg.experiment} {name}", unit="ep",
               dynamic_ncols=True)
    while progress["episodes"] < stage.episodes:
        step = learner.collect(env, progress, stage.episodes)
        progress["episodes"] += len(step.episodes)
        progress["updates"] += int(step.updated)
        if step.on_policy:
            kept = step.episodes.exclude("steps").cpu()  # as checkpoints load it
            kept.set("first_move", step.episodes["steps", "move"][:, 0].cpu())  # for the table agreement
            progress["window"].append(kept)
        else:
            progress["taught" if step.taught else "explored"] += len(step.episodes)
        episodes = progress["episodes"]
        bar.update(len(step.episodes))
        if progress["window"] and (episodes >= progress["next_log"] or episodes >= stage.episodes):
            metrics = window_metrics(progress, learner, stage.level, profile.resolution, start)
            for key, value in metrics.items():
                if key != "episodes":
                    logger.log_scalar(key, value, step=episodes)
            bar.set_postfix(acc=f"{metrics['accuracy']:.3f}", moves=f"{metrics['moves']:.2f}")
            progress.update(last=metrics, window=[], next_log=progress["next_log"] + profile.log_every)
        if episodes >= progress["next_ckpt"] and learner.idle:  # only between updates: nothing half-used
            progress["seconds"] = time.time() - start
            progress["next_ckpt"] += profile.checkpoint_every
            save_stage(out / "checkpoints" / f"episodes_{episodes}.pt", agent, learner, env, progress, meta, config)
            for old in checkpoints_newest_first(out)[profile.keep_checkpoints:]:
                old.unlink()
    bar.close()
    progress["seconds"] = time.time() - start
    # a stage acted wholly by the teacher (or by exploration) has no window of its own policy's episodes
    last = progress["last"] or {"accuracy": None, "moves": None, "return": None}
    # no replay in final.pt: the next stage starts its own, and a finished stage is never resumed
    save_stage(out / "final.pt", agent, learner, env, progress, meta, config, replay=False)
    result = {**meta, "episodes": progress["episodes"], "explored_episodes": progress["explored"],
              "taught_episodes": progress["taught"], "updates": progress["updates"],
              "wall_clock_seconds": round(progress["seconds"], 1), "resumed": resumed is not None,
              "train_accuracy": last["accuracy"], "train_moves": last["moves"], "train_return": last["return"]}
    atomic_write_text(out / "results.json", json.dumps(result, indent=2) + "\n")
    if cfg.prune_checkpoints:  # they only serve to resume this stage, which is now finished
        for path in checkpoints_newest_first(out):
            path.unlink()
    own = (f"last accuracy {last['accuracy']:.3f}, moves {last['moves']:.2f}" if progress["last"]
           else "none of them its own policy's (taught or explored)")
    log.info("%s: %d episodes in %.0f s, %s", name, progress["episodes"], progress["seconds"], own)
    return result
