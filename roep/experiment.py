"""One experiment: a curriculum (or one stage) of one policy, seed and holdout draw.

    Experiment(cfg).run()

Set-up chain: validate the config (cheap, before anything renders) -> stages to train -> for each
stage: environment, agent (from the previous stage or init_from), loss, optimiser, logger -> train
-> final.pt and results.json. Files under run_dir/<stage>/:
    checkpoints/episodes_<n>.pt   model, optimiser, RNG states and counters (the last K kept)
    final.pt                      the same at the end of the stage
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
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from roep.config import STAGE_ORDER, ConfigError, validate
from roep.env import ROEPEnv, TabletopRenderer
from roep.evaluation import episode_metrics
from roep.io import atomic_path, atomic_write_text
from roep.losses import ROEPLoss
from roep.modules import Agent, mover
from roep.rollout import collect_episodes
from roep.scenes import draw_holdout

log = logging.getLogger(__name__)
CHECKPOINT_VERSION = 1


def holdout_pairs(holdout: str, seed: int) -> frozenset:
    return frozenset() if str(holdout) == "none" else draw_holdout(int(holdout), seed)


def stage_seed(seed: int, stage: str) -> int:
    """Training seed of a stage's scenes; test seeds (evaluation) live far from these."""
    return 1000 * int(seed) + STAGE_ORDER.index(stage) + 1


def rng_state(env: ROEPEnv) -> dict:
    return {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate(),
            "scenes": env.sampler.rng.bit_generator.state}


def save_checkpoint(path: Path, **content) -> None:
    with atomic_path(path) as tmp:
        torch.save({"version": CHECKPOINT_VERSION, **content}, tmp)


class PredictionReplay:
    """Extra prediction-only updates on recent episodes (a torchrl replay buffer of their features).

    The existence prediction is supervised, so replaying stored frames with their labels is exact;
    the REINFORCE loss is on-policy and is only applied to fresh episodes. Features are kept in
    bfloat16 to halve the memory. `profile.replay_updates=0` (the paper profile) switches it off.
    """

    def __init__(self, loss_fn: ROEPLoss, capacity: int, batch_size: int, updates: int):
        from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

        self.loss_fn, self.updates = loss_fn, updates
        self.buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(capacity), batch_size=batch_size)

    def update(self, fresh, optimizer) -> None:
        stored = fresh.select("label", ("steps", "mask"), ("steps", "query"), ("steps", "features"))
        stored.set(("steps", "features"), stored["steps", "features"].to(torch.bfloat16))
        self.buffer.extend(stored)
        for _ in range(self.updates):
            batch = self.buffer.sample()
            batch.set(("steps", "features"), batch["steps", "features"].to(torch.float32))
            loss = self.loss_fn(batch)["loss_prediction"]
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()


def load_agent(checkpoint: str | Path) -> tuple[Agent, dict]:
    """The agent saved in `checkpoint` (built with the perception settings of its run) and the file."""
    state = torch.load(checkpoint, map_location="cpu", weights_only=False)
    p = state["config"]["perception"]
    agent = Agent(weights="random", input_size=p["input_size"], dropout=p["dropout"], fusion=p["fusion"])
    agent.load_state_dict(state["model"])  # the backbone's weights come with the checkpoint
    agent.backbone.module.weights_used = state["meta"]["backbone_weights"]
    return agent, state


class Experiment:
    def __init__(self, cfg: DictConfig):
        validate(cfg)
        self.cfg = cfg
        self.run_dir = Path(cfg.run_dir)
        if cfg.stage is not None:  # +stage=Lx: that stage alone
            name = str(cfg.stage.level)
            self.stages = [(name, cfg.stage)]
            self.init_from = Path(cfg.init_from) if cfg.init_from else self._previous_final(name)
        else:
            self.stages = [(name, cfg.stages[name]) for name in STAGE_ORDER if name in cfg.stages]
            self.init_from = Path(cfg.init_from) if cfg.init_from else None
        self.holdout = holdout_pairs(cfg.holdout, cfg.seed)
        self._renderer = None

    def _previous_final(self, name: str) -> Path | None:
        index = STAGE_ORDER.index(name)
        if index == 0:
            return None
        previous = self.run_dir / STAGE_ORDER[index - 1] / "final.pt"
        if not previous.is_file():
            raise ConfigError(f"+stage={name} starts from the {STAGE_ORDER[index - 1]} model, but {previous} "
                              f"does not exist; train {STAGE_ORDER[index - 1]} first or give init_from=PATH")
        return previous

    @property
    def renderer(self) -> TabletopRenderer:
        if self._renderer is None:
            self._renderer = TabletopRenderer(self.cfg.profile.resolution)
        return self._renderer

    def build_agent(self) -> Agent:
        p = self.cfg.perception
        return Agent(weights=p.weights, input_size=p.input_size, dropout=p.dropout, fusion=p.fusion)

    def run(self) -> list[dict]:
        self.run_dir.mkdir(parents=True, exist_ok=True)
        atomic_write_text(self.run_dir / "config.yaml", OmegaConf.to_yaml(self.cfg, resolve=True))
        results, init = [], self.init_from
        for name, stage in self.stages:
            results.append(self.train_stage(name, stage, init))
            init = self.run_dir / name / "final.pt"
        return results

    def train_stage(self, name: str, stage: DictConfig, init: Path | None) -> dict:
        cfg, profile = self.cfg, self.cfg.profile
        out = self.run_dir / name
        seed = stage_seed(cfg.seed, name)
        torch.manual_seed(seed)
        np.random.seed(seed)
        random.seed(seed)
        env = ROEPEnv(stage.level, batch_size=profile.parallel_episodes, resolution=profile.resolution, seed=seed,
                      holdout_pairs=self.holdout, renderer=self.renderer)
        agent = self.build_agent()
        if init is not None:
            state = torch.load(init, map_location="cpu", weights_only=False)
            agent.load_state_dict(state["model"])
            log.info("%s: starting from %s", name, init)
        policy = agent.policy(mover(cfg.policy.name, agent))
        loss_fn = ROEPLoss(agent, alpha=stage.alpha, beta=stage.beta, train_actor=cfg.policy.name == "learned")
        replay = self._replay(agent)
        optimizer = torch.optim.Adam([p for p in agent.parameters() if p.requires_grad], lr=cfg.optim.lr)
        logger = self._logger(out)
        episodes, updates, start = 0, 0, time.time()
        window, pending, losses = [], [], {}
        meta = self._meta(name, stage, agent, init)
        bar = tqdm(total=stage.episodes, desc=f"{cfg.experiment} {name}", unit="ep", dynamic_ncols=True)
        next_log, next_ckpt = profile.log_every, profile.checkpoint_every
        while episodes < stage.episodes:
            agent.eval()  # acting: no dropout; the loss recomputes the forward pass in train mode
            batch = collect_episodes(env, policy, agent.initial_memory(env.batch_size[0]))
            episodes += len(batch)
            pending.append(batch)
            window.append(batch.exclude("steps"))
            if sum(len(b) for b in pending) >= profile.episodes_per_update or episodes >= stage.episodes:
                agent.train()
                fresh = torch.cat(pending)
                losses = loss_fn(fresh)
                optimizer.zero_grad()
                sum(losses.values()).backward()
                optimizer.step()
                updates += 1
                pending = []
                if replay is not None:
                    replay.update(fresh, optimizer)
            bar.update(len(batch))
            if episodes >= next_log or episodes >= stage.episodes:
                metrics = episode_metrics(torch.cat(window))
                metrics.update({k: v.item() for k, v in losses.items()},
                               episodes_per_second=episodes / (time.time() - start))
                for key, value in metrics.items():
                    if key != "episodes":
                        logger.log_scalar(key, value, step=episodes)
                bar.set_postfix(acc=f"{metrics['accuracy']:.3f}", moves=f"{metrics['moves']:.2f}")
                last, window, next_log = metrics, [], next_log + profile.log_every
            if episodes >= next_ckpt:
                self._checkpoint(out / "checkpoints" / f"episodes_{episodes}.pt", agent, optimizer, env,
                                 episodes, updates, meta)
                next_ckpt += profile.checkpoint_every
        bar.close()
        seconds = time.time() - start
        self._save(out / "final.pt", agent, optimizer, env, episodes, updates, meta)
        result = {**meta, "episodes": episodes, "updates": updates, "wall_clock_seconds": round(seconds, 1),
                  "train_accuracy": last["accuracy"], "train_moves": last["moves"], "train_return": last["return"]}
        atomic_write_text(out / "results.json", json.dumps(result, indent=2) + "\n")
        log.info("%s: %d episodes in %.0f s, last accuracy %.3f, moves %.2f", name, episodes, seconds,
                 last["accuracy"], last["moves"])
        return result

    def _meta(self, name: str, stage: DictConfig, agent: Agent, init: Path | None) -> dict:
        """What a stage's results must state: who trained, how, and every change of the paper's protocol."""
        cfg, profile = self.cfg, self.cfg.profile
        return {
            "stage": name, "level": stage.level, "seed": int(cfg.seed), "policy": cfg.policy.name,
            "holdout": str(cfg.holdout), "backbone_weights": agent.weights_used, "profile": profile.name,
            "resolution": int(profile.resolution), "input_size": int(cfg.perception.input_size),
            "fusion": cfg.perception.fusion, "lr": float(cfg.optim.lr), "alpha": float(stage.alpha),
            "beta": float(stage.beta), "parallel_episodes": int(profile.parallel_episodes),
            "episodes_per_update": int(profile.episodes_per_update), "replay_updates": int(profile.replay_updates),
            "init_from": str(init) if init else None,
        }

    def _replay(self, agent: Agent) -> "PredictionReplay | None":
        p = self.cfg.profile
        if p.replay_updates == 0:
            return None
        return PredictionReplay(ROEPLoss(agent, train_actor=False), p.replay_capacity, p.episodes_per_update,
                                p.replay_updates)

    def _logger(self, out: Path):
        from torchrl.record.loggers import get_logger

        backend = self.cfg.logger.backend
        kwargs = {"wandb_kwargs": {"project": "roep", "dir": str(out)}} if backend == "wandb" else {}
        return get_logger(backend, logger_name=str(out), experiment_name="logs", **kwargs)

    def _save(self, path, agent, optimizer, env, episodes, updates, meta) -> None:
        save_checkpoint(path, model=agent.state_dict(), optimizer=optimizer.state_dict(), rng=rng_state(env),
                        episodes=episodes, updates=updates, meta=meta,
                        config=OmegaConf.to_container(self.cfg, resolve=True))

    def _checkpoint(self, path, agent, optimizer, env, episodes, updates, meta) -> None:
        self._save(path, agent, optimizer, env, episodes, updates, meta)
        kept = sorted(path.parent.glob("episodes_*.pt"), key=lambda p: int(p.stem.split("_")[1]))
        for old in kept[: -self.cfg.profile.keep_checkpoints]:
            old.unlink()
