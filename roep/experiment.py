"""One experiment: a curriculum (or one stage) of one policy, seed and holdout draw.

    Experiment(cfg).run()

Set-up chain: validate the config (cheap, before anything renders) -> stages to train -> for each
stage: environment, agent (from the previous stage or init_from), loss, optimiser, logger -> train
-> final.pt and results.json. Files under run_dir/<stage>/:
    checkpoints/episodes_<n>.pt   model, optimiser, replay, RNG states and counters (the last K kept;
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
CHECKPOINT_VERSION = 2


def holdout_pairs(holdout: str, seed: int) -> frozenset:
    return frozenset() if str(holdout) == "none" else draw_holdout(int(holdout), seed)


def stage_seed(seed: int, stage: str) -> int:
    """Training seed of a stage's scenes; test seeds (evaluation) live far from these."""
    return 1000 * int(seed) + STAGE_ORDER.index(stage) + 1


def rng_state(env: ROEPEnv) -> dict:
    return {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate(),
            "scenes": env.sampler.rng.bit_generator.state}


def set_rng_state(env: ROEPEnv, state: dict) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])
    env.sampler.rng.bit_generator.state = state["scenes"]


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


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be read or belongs to another configuration; one line for the user."""


def read_checkpoint(path: str | Path) -> dict:
    """torch.load with a clear error for a missing, truncated or corrupted file."""
    if not Path(path).is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    try:
        state = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # torch raises RuntimeError, EOFError, UnpicklingError... for a damaged file
        raise CheckpointError(f"checkpoint {path} is truncated or corrupted ({type(exc).__name__}: "
                              f"{str(exc).splitlines()[0] if str(exc) else 'no detail'})") from None
    missing = [k for k in ("version", "model", "config", "meta", "episodes") if k not in state]
    if missing:
        raise CheckpointError(f"checkpoint {path} is not a ROEP checkpoint (missing {', '.join(missing)})")
    return state


# Settings a checkpoint must share with the run that loads it: the model's shapes and the holdout draw
# (a model that saw held-out pairs must not be tested on them); resuming also needs the rest of the run.
MODEL_KEYS = ("perception.input_size", "perception.fusion", "holdout_draw")
RESUME_KEYS = MODEL_KEYS + ("seed", "holdout", "policy.name", "profile.name", "profile.resolution")


def _setting(config: dict, key: str):
    if key == "holdout_draw":
        return sorted(map(sorted, holdout_pairs(config["holdout"], config["seed"])))
    value = config
    for part in key.split("."):
        value = value[part]
    return value


def check_compatible(saved: dict, current: dict, keys, what: str) -> None:
    for key in keys:
        a, b = _setting(saved, key), _setting(current, key)
        if a != b:
            if key == "holdout_draw":
                a, b = (f"holdout={c['holdout']} seed={c['seed']}" for c in (saved, current))
                key = "the holdout draw"
            raise CheckpointError(f"{what} differs from this run in {key}: it has {a}, this run {b}")


def load_agent(checkpoint: str | Path) -> tuple[Agent, dict]:
    """The agent saved in `checkpoint` (built with the perception settings of its run) and the file."""
    state = read_checkpoint(checkpoint)
    p = state["config"]["perception"]
    agent = Agent(weights="random", input_size=p["input_size"], dropout=p["dropout"], fusion=p["fusion"])
    agent.load_state_dict(state["model"])  # the backbone's weights come with the checkpoint
    agent.backbone.module.weights_used = state["meta"]["backbone_weights"]
    return agent, state


def checkpoints_newest_first(out: Path) -> list[Path]:
    found = sorted((out / "checkpoints").glob("episodes_*.pt"), key=lambda p: int(p.stem.split("_")[1]))
    return found[::-1]


def truncate_scalars(log_dir: Path, last_step: int) -> None:
    """Drop CSV log rows written after the checkpoint we resume from, so none is duplicated."""
    for csv in log_dir.rglob("scalars/*.csv"):
        rows = [r for r in csv.read_text().splitlines() if r and int(r.split(",")[0]) <= last_step]
        atomic_write_text(csv, "".join(f"{r}\n" for r in rows))


class Experiment:
    def __init__(self, cfg: DictConfig):
        validate(cfg)
        self.cfg = cfg
        self.config = OmegaConf.to_container(cfg, resolve=True)
        self.run_dir = Path(cfg.run_dir)
        if cfg.stage is not None:  # +stage=Lx: that stage alone
            name = str(cfg.stage.level)
            self.stages = [(name, cfg.stage)]
            self.init_from = Path(cfg.init_from) if cfg.init_from else self._previous_final(name)
        else:
            self.stages = [(name, cfg.stages[name]) for name in STAGE_ORDER if name in cfg.stages]
            self.init_from = Path(cfg.init_from) if cfg.init_from else None
        self.holdout = holdout_pairs(cfg.holdout, cfg.seed)
        self._check_run_dir()
        if self.init_from is not None:
            try:
                check_compatible(read_checkpoint(self.init_from)["config"], self.config, MODEL_KEYS,
                                 f"init_from={self.init_from}")
            except CheckpointError as exc:
                raise ConfigError(str(exc)) from None
        self._renderer = None

    def _check_run_dir(self) -> None:
        """Never overwrite finished work: an existing run continues only with resume=true, and only
        with the settings it was started with."""
        stages = [self.run_dir / name for name, _ in self.stages]
        started = [s for s in stages if (s / "final.pt").exists() or checkpoints_newest_first(s)]
        if not started:
            return
        if not self.cfg.resume:
            raise ConfigError(f"run_dir={str(self.run_dir)!r} already holds a run ({started[0].name} started); "
                              "resume=true continues it, or give another run_dir")
        saved = self.run_dir / "config.yaml"
        if saved.is_file():
            try:
                check_compatible(OmegaConf.to_container(OmegaConf.load(saved)), self.config, RESUME_KEYS,
                                 f"the run in {self.run_dir}")
            except CheckpointError as exc:
                raise ConfigError(f"resume=true: {exc}") from None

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

    def build_optimizer(self, agent: Agent) -> torch.optim.Optimizer:
        """Adam; the move policy and its baseline may get their own learning rate (optim.actor_lr).
        Under Adam, alpha barely scales their steps (they see no other loss), so this is the knob."""
        acting = {id(p) for m in (agent.actor, agent.baseline) for p in m.parameters()}
        trainable = [p for p in agent.parameters() if p.requires_grad]
        groups = [{"params": [p for p in trainable if id(p) not in acting]},
                  {"params": [p for p in trainable if id(p) in acting], "lr": self.cfg.optim.actor_lr or self.cfg.optim.lr}]
        return torch.optim.Adam(groups, lr=self.cfg.optim.lr)

    def run(self) -> list[dict]:
        if self.cfg.deterministic:
            torch.use_deterministic_algorithms(True)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        if not (self.run_dir / "config.yaml").is_file() or not self.cfg.resume:
            atomic_write_text(self.run_dir / "config.yaml", OmegaConf.to_yaml(self.cfg, resolve=True))
        results, init = [], self.init_from
        for name, stage in self.stages:
            results.append(self.finished(name) or self.train_stage(name, stage, init))
            init = self.run_dir / name / "final.pt"
        if self.cfg.evaluate:
            self.evaluate(init)
        return results

    def finished(self, name: str) -> dict | None:
        """The results of a stage that already ran to its end (resume=true), else None."""
        out = self.run_dir / name
        if not (self.cfg.resume and (out / "results.json").is_file() and (out / "final.pt").is_file()):
            return None
        try:
            read_checkpoint(out / "final.pt")
        except CheckpointError as exc:
            log.warning("%s; training %s again, from its last good checkpoint if one is left", exc, name)
            return None
        log.info("%s: finished earlier, kept (%s)", name, out / "results.json")
        return json.loads((out / "results.json").read_text())

    def evaluate(self, final: Path) -> None:
        from roep.evaluation import eval_path, evaluate_checkpoint, is_fresh

        done = eval_path(final, None)
        if self.cfg.resume and is_fresh(done, final):
            log.info("evaluation of %s: kept (%s)", final, done)
            return
        test_sets = list(self.cfg.test_sets) if self.cfg.test_sets else None
        report, out = evaluate_checkpoint(final, test_sets)
        summary = ", ".join(f"{k} {100 * v['accuracy']:.1f}% / {v['moves']:.2f} moves"
                            for k, v in report["test_sets"].items())
        log.info("evaluated %s: %s -> %s", final, summary, out)

    def resume_point(self, out: Path) -> dict | None:
        """The newest readable checkpoint of a stage (resume=true), skipping damaged ones."""
        if not self.cfg.resume:
            return None
        for path in checkpoints_newest_first(out):
            try:
                state = read_checkpoint(path)
                check_compatible(state["config"], self.config, RESUME_KEYS, f"checkpoint {path}")
            except CheckpointError as exc:
                log.warning("%s; falling back to an earlier checkpoint", exc)
                continue
            log.info("%s: resuming from %s (episode %d)", out.name, path, state["episodes"])
            return state
        return None

    def train_stage(self, name: str, stage: DictConfig, init: Path | None) -> dict:
        cfg, profile = self.cfg, self.cfg.profile
        out = self.run_dir / name
        seed = stage_seed(cfg.seed, name)
        torch.manual_seed(seed)
        np.random.seed(seed)
        random.seed(seed)
        env = ROEPEnv(stage.level, batch_size=profile.parallel_episodes, resolution=profile.resolution, seed=seed,
                      holdout_pairs=self.holdout, renderer=self.renderer, query_pixels=False)
        agent = self.build_agent()
        policy = agent.policy(mover(cfg.policy.name, agent))
        meta = self._meta(name, stage, agent, init)
        explore, warmup = meta["explore"], meta["actor_warmup"]
        exploring = agent.policy(mover("random", agent)) if explore > 0 else None
        loss_fn = ROEPLoss(agent, alpha=stage.alpha, beta=stage.beta, train_actor=cfg.policy.name == "learned",
                           entropy=stage.entropy, advantage=profile.advantage)
        replay = self._replay(agent)
        optimizer = self.build_optimizer(agent)
        progress = {"episodes": 0, "explored": 0, "updates": 0, "seconds": 0.0, "next_log": profile.log_every,
                    "next_ckpt": profile.checkpoint_every, "window": [], "last": None}
        resumed = self.resume_point(out)
        if resumed is not None:
            agent.load_state_dict(resumed["model"])
            optimizer.load_state_dict(resumed["optimizer"])
            if replay is not None:
                replay.buffer.load_state_dict(resumed["replay"])
            set_rng_state(env, resumed["rng"])
            progress.update(resumed["progress"])
            truncate_scalars(out / "logs", progress["episodes"])
        elif init is not None:
            agent.load_state_dict(read_checkpoint(init)["model"])
            log.info("%s: starting from %s", name, init)
            if name in profile.fresh_actor_stages:
                agent.reset_move_policy()
                log.info("%s: the move policy and its baseline start afresh (profile.fresh_actor_stages)", name)
        logger = self._logger(out)
        start = time.time() - progress["seconds"]
        pending, losses = [], {}
        bar = tqdm(total=stage.episodes, initial=progress["episodes"], desc=f"{cfg.experiment} {name}", unit="ep",
                   dynamic_ncols=True)
        while progress["episodes"] < stage.episodes:
            agent.eval()  # acting: no dropout; the loss recomputes the forward pass in train mode
            if progress["explored"] < explore * progress["episodes"]:
                # off-policy for the move policy, so only the prediction learns from it
                batch = collect_episodes(env, exploring, agent.initial_memory(env.batch_size[0]))
                progress["explored"] += len(batch)
                agent.train()
                replay.update(batch, optimizer)
            else:
                batch = collect_episodes(env, policy, agent.initial_memory(env.batch_size[0]))
                pending.append(batch)
                progress["window"].append(batch.exclude("steps"))
            progress["episodes"] += len(batch)
            episodes = progress["episodes"]
            if pending and (sum(len(b) for b in pending) >= profile.episodes_per_update or episodes >= stage.episodes):
                agent.train()
                fresh = torch.cat(pending)
                losses = loss_fn(fresh)
                if episodes <= warmup:  # the move policy stays as initialised
                    losses.update(loss_actor=torch.zeros(()), loss_entropy=torch.zeros(()))
                optimizer.zero_grad()
                sum(losses.values()).backward()
                optimizer.step()
                progress["updates"] += 1
                pending = []
                if replay is not None:
                    replay.update(fresh, optimizer)
            bar.update(len(batch))
            if progress["window"] and (episodes >= progress["next_log"] or episodes >= stage.episodes):
                metrics = episode_metrics(torch.cat(progress["window"]))
                metrics.update({k: v.item() for k, v in losses.items()},
                               episodes_per_second=episodes / (time.time() - start))
                for key, value in metrics.items():
                    if key != "episodes":
                        logger.log_scalar(key, value, step=episodes)
                bar.set_postfix(acc=f"{metrics['accuracy']:.3f}", moves=f"{metrics['moves']:.2f}")
                progress.update(last=metrics, window=[], next_log=progress["next_log"] + profile.log_every)
            if episodes >= progress["next_ckpt"] and not pending:  # only between updates: nothing half-used
                progress["seconds"] = time.time() - start
                progress["next_ckpt"] += profile.checkpoint_every
                self._checkpoint(out / "checkpoints" / f"episodes_{episodes}.pt", agent, optimizer, env, replay,
                                 progress, meta)
        bar.close()
        progress["seconds"] = time.time() - start
        last = progress["last"]
        # no replay in final.pt: the next stage starts its own, and a finished stage is never resumed
        self._save(out / "final.pt", agent, optimizer, env, None, progress, meta)
        result = {**meta, "episodes": progress["episodes"], "explored_episodes": progress["explored"],
                  "updates": progress["updates"],
                  "wall_clock_seconds": round(progress["seconds"], 1), "resumed": resumed is not None,
                  "train_accuracy": last["accuracy"], "train_moves": last["moves"], "train_return": last["return"]}
        atomic_write_text(out / "results.json", json.dumps(result, indent=2) + "\n")
        if cfg.prune_checkpoints:  # they only serve to resume this stage, which is now finished
            for path in checkpoints_newest_first(out):
                path.unlink()
        log.info("%s: %d episodes in %.0f s, last accuracy %.3f, moves %.2f", name, progress["episodes"],
                 progress["seconds"], last["accuracy"], last["moves"])
        return result

    def _meta(self, name: str, stage: DictConfig, agent: Agent, init: Path | None) -> dict:
        """What a stage's results must state: who trained, how, and every change of the paper's protocol."""
        cfg, profile = self.cfg, self.cfg.profile
        learned = cfg.policy.name == "learned"
        return {
            "stage": name, "level": stage.level, "seed": int(cfg.seed), "policy": cfg.policy.name,
            "holdout": str(cfg.holdout), "backbone_weights": agent.weights_used, "profile": profile.name,
            "resolution": int(profile.resolution), "input_size": int(cfg.perception.input_size),
            "fusion": cfg.perception.fusion, "lr": float(cfg.optim.lr),
            "actor_lr": float(cfg.optim.actor_lr or cfg.optim.lr), "alpha": float(stage.alpha),
            "beta": float(stage.beta), "entropy": float(stage.entropy), "parallel_episodes": int(profile.parallel_episodes),
            "episodes_per_update": int(profile.episodes_per_update), "replay_updates": int(profile.replay_updates),
            "init_from": str(init) if init else None,
            "fresh_actor": name in profile.fresh_actor_stages,
            # only the learned move policy is warmed up, and only it explores
            "actor_warmup": int(profile.actor_warmup) if learned and name in profile.fresh_actor_stages else 0,
            "explore": float(profile.explore.get(name, 0.0)) if learned else 0.0,
            "advantage": str(profile.advantage),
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

    def _save(self, path, agent, optimizer, env, replay, progress, meta) -> None:
        save_checkpoint(path, model=agent.state_dict(), optimizer=optimizer.state_dict(), rng=rng_state(env),
                        replay=replay.buffer.state_dict() if replay is not None else None, progress=progress,
                        episodes=progress["episodes"], updates=progress["updates"], meta=meta, config=self.config)

    def _checkpoint(self, path, agent, optimizer, env, replay, progress, meta) -> None:
        self._save(path, agent, optimizer, env, replay, progress, meta)
        for old in checkpoints_newest_first(path.parent.parent)[self.cfg.profile.keep_checkpoints:]:
            old.unlink()
