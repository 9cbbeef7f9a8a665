"""One experiment: a curriculum (or one stage) of one policy, seed and holdout draw.

    Experiment(cfg).run()

Set-up chain: validate the config (cheap, before anything renders) -> stages to train -> for each
stage: environment, agent (from the previous stage or init_from), learner (roep.learner: losses,
optimiser, replay; profile.learner), logger -> train -> final.pt and results.json. run_dir defaults
to Hydra's output directory (hydra.run.dir, or hydra.sweep.dir/subdir under -m). Files under run_dir/<stage>/:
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
import shutil
import time
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDict
from tqdm import tqdm

from roep.checkpoint import (
    MODEL_KEYS,
    MOVE_POLICY_KEYS,
    MOVE_POLICY_PARTS,
    RESUME_KEYS,
    check_compatible,
    check_tally_excess,
    checkpoints_newest_first,
    first_difference,
    read_checkpoint,
    rng_state,
    save_checkpoint,
    set_rng_state,
    widen_predictor,
)
from roep.choices import ACTING_DEFAULTS
from roep.config import STAGE_ORDER, validate
from roep.devices import resolve_device, resolve_workers, where_it_runs
from roep.env import ROEPEnv, camera_settings
from roep.env.workers import make_renderer
from roep.errors import CheckpointError, ConfigError
from roep.evaluation import episode_metrics, first_move_agreement
from roep.io import atomic_write_text
from roep.learner import LEARNERS, Learner, teacher_seen
from roep.modules import Agent
from roep.modules.policies import SEEN
from roep.scenes import LEVELS
from roep.scenes.testsets import holdout_pairs

log = logging.getLogger(__name__)

# settings that do not change how a stage without object pairs trains (holdout_free_from)
TAKE_OVER_IGNORES = ("holdout", "experiment", "run_dir", "outputs", "holdout_free_from", "init_from", "resume",
                     "prune_checkpoints", "evaluate", "test_sets", "logger", "stages", "stage")


def stage_seed(seed: int, stage: str) -> int:
    """Training seed of a stage's scenes; test seeds (evaluation) live far from these."""
    return 1000 * int(seed) + STAGE_ORDER.index(stage) + 1


def default_run_dir(cfg) -> Path:
    """Where a run goes when run_dir is not set: Hydra's output directory (hydra.run.dir, or
    hydra.sweep.dir/subdir under -m), else outputs/<profile>/<experiment> (no Hydra app, e.g. compose)."""
    from hydra.core.hydra_config import HydraConfig

    if HydraConfig.initialized():
        return Path(HydraConfig.get().runtime.output_dir)
    return Path(cfg.outputs) / str(cfg.profile.name) / str(cfg.experiment)


def truncate_scalars(log_dir: Path, last_step: int) -> None:
    """Drop CSV log rows written after the checkpoint we resume from, so none is duplicated."""
    for csv in log_dir.rglob("scalars/*.csv"):
        rows = [r for r in csv.read_text().splitlines() if r and int(r.split(",")[0]) <= last_step]
        atomic_write_text(csv, "".join(f"{r}\n" for r in rows))


class Experiment:
    def __init__(self, cfg: DictConfig):
        validate(cfg)
        self.cfg = cfg
        self.run_dir = Path(cfg.run_dir) if cfg.run_dir is not None else default_run_dir(cfg)
        self.config = OmegaConf.to_container(cfg, resolve=True)
        self.config["run_dir"] = str(self.run_dir)
        if cfg.stage is not None:  # +stage=Lx: that stage alone
            name = str(cfg.stage.level)
            self.stages = [(name, cfg.stage)]
            self.init_from = Path(cfg.init_from) if cfg.init_from else self._previous_final(name)
        else:
            self.stages = [(name, cfg.stages[name]) for name in STAGE_ORDER if name in cfg.stages]
            self.init_from = Path(cfg.init_from) if cfg.init_from else None
        self.holdout = holdout_pairs(cfg.holdout, cfg.seed)
        self.device = resolve_device(cfg.device)
        self.workers = resolve_workers(cfg.env.workers)
        self._check_run_dir()
        if self.init_from is not None:
            keys = MODEL_KEYS
            if self.stages[0][0] in cfg.profile.fresh_actor_stages:  # its move policy starts afresh anyway
                keys = tuple(k for k in MODEL_KEYS if k not in MOVE_POLICY_KEYS)
            try:
                saved = read_checkpoint(self.init_from)["config"]
                check_compatible(saved, self.config, keys, f"init_from={self.init_from}")
                check_tally_excess(saved, self.config, f"init_from={self.init_from}")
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
    def renderer(self):
        """One renderer for every stage: a TabletopRenderer, or a RenderPool with env.workers > 1."""
        if self._renderer is None:
            self._renderer = make_renderer(workers=self.workers, **camera_settings(self.cfg.profile))
        return self._renderer

    def build_agent(self) -> Agent:
        p = self.cfg.perception
        agent = Agent(weights=p.weights, input_size=p.input_size, dropout=p.dropout, fusion=p.fusion,
                      autocast=p.autocast, move_input=p.move_input, greedy_moves=self.cfg.profile.greedy_moves,
                      tally_excess=p.tally_excess, stop_when_sure=self.cfg.profile.stop_when_sure,
                      stop_when_sure_from=self.cfg.profile.stop_when_sure_from,
                      stop_when_named=self.cfg.profile.stop_when_named)
        return agent.to(self.device)

    def build_learner(self, agent: Agent, stage: DictConfig, meta: dict) -> Learner:
        """The stage's learning rule (profile.learner, roep.learner.LEARNERS)."""
        cfg = self.cfg
        return LEARNERS[cfg.profile.learner](agent, stage, cfg.profile, cfg.optim, cfg.policy.name, meta)

    def run(self) -> list[dict]:
        if self.cfg.deterministic:
            torch.use_deterministic_algorithms(True)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        if not (self.run_dir / "config.yaml").is_file() or not self.cfg.resume:
            atomic_write_text(self.run_dir / "config.yaml", OmegaConf.to_yaml(self.config))
        results, init = [], self.init_from
        for name, stage in self.stages:
            results.append(self.finished(name) or self.take_over(name, stage, init) or self.train_stage(name, stage, init))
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

    def take_over(self, name: str, stage: DictConfig, init: Path | None) -> dict | None:
        """A first stage whose scenes hold one object (L1) trains the same whatever pairs are held out:
        with holdout != none, take it over from the run in holdout_free_from (by default this seed's
        holdout=none run) where that run finished it with the same settings, else None (train it)."""
        cfg = self.cfg
        if str(cfg.holdout) == "none" or not cfg.holdout_free_from or init is not None:
            return None
        if set(LEVELS[stage.level]) != {"one"}:
            return None
        source = Path(cfg.holdout_free_from) / name
        if not ((source / "results.json").is_file() and (source / "final.pt").is_file()):
            return None
        try:
            state = read_checkpoint(source / "final.pt")
        except CheckpointError as exc:
            log.warning("%s: not taken over (%s)", name, exc)
            return None
        source_results = json.loads((source / "results.json").read_text())
        saved = state["config"]
        differs = ("init_from" if source_results.get("init_from") else None) or first_difference(
            {k: v for k, v in saved.items() if k not in TAKE_OVER_IGNORES},
            {k: v for k, v in self.config.items() if k not in TAKE_OVER_IGNORES}) or first_difference(
            saved.get("stage") or saved.get("stages", {}).get(name), OmegaConf.to_container(stage, resolve=True),
            "stage.")
        if differs:
            log.info("%s: trained here, not taken over from %s (it differs in %s)", name, source, differs)
            return None
        out = self.run_dir / name
        if (source / "logs").is_dir():
            shutil.copytree(source / "logs", out / "logs", dirs_exist_ok=True)
        meta = {**self._meta(name, stage, self.build_agent(), None), "taken_over_from": str(source)}
        state.pop("version")
        save_checkpoint(out / "final.pt", **{**state, "config": self.config, "meta": meta})
        result = {**source_results, **meta, "wall_clock_seconds": 0.0,
                  "source_wall_clock_seconds": source_results["wall_clock_seconds"]}
        atomic_write_text(out / "results.json", json.dumps(result, indent=2) + "\n")  # last: marks it finished
        log.info("%s: taken over from %s (one object per scene: the held-out pairs do not change it)", name, source)
        return result

    def evaluate(self, final: Path) -> None:
        from roep.evaluation import eval_path, evaluate_checkpoint, is_fresh

        done = eval_path(final, None)
        acting = {key: self.cfg.profile[key] for key in ACTING_DEFAULTS}
        if self.cfg.resume and is_fresh(done, final, acting):
            log.info("evaluation of %s: kept (%s)", final, done)
            return
        test_sets = list(self.cfg.test_sets) if self.cfg.test_sets else None
        report, out = evaluate_checkpoint(final, test_sets, device=self.device, workers=self.workers, **acting)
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
        """Set up the stage (seeds, env, agent, learner; resume or start from `init`), then drive the
        learner to the stage's episode count, logging and checkpointing between its updates."""
        cfg, profile = self.cfg, self.cfg.profile
        out = self.run_dir / name
        seed = stage_seed(cfg.seed, name)
        torch.manual_seed(seed)
        np.random.seed(seed)
        random.seed(seed)
        env = ROEPEnv(stage.level, batch_size=profile.parallel_episodes, seed=seed, holdout_pairs=self.holdout,
                      renderer=self.renderer, query_pixels=False, **camera_settings(profile))
        agent = self.build_agent()
        meta = self._meta(name, stage, agent, init)
        learner = self.build_learner(agent, stage, meta)
        progress = {"episodes": 0, "explored": 0, "taught": 0, "updates": 0, "seconds": 0.0, "next_log": profile.log_every,
                    "next_ckpt": profile.checkpoint_every, "window": [], "last": None}
        resumed = self.resume_point(out)
        if resumed is not None:
            agent.load_state_dict(resumed["model"])
            learner.load_state_dict(resumed)
            set_rng_state(env.sampler.rng, resumed["rng"])
            progress.update(resumed["progress"])
            progress["window"] = [TensorDict(w, batch_size=[len(w["label"])]) for w in progress["window"]]
            for w in progress["window"]:  # a window saved before first moves were kept: not counted
                if "first_move" not in w.keys():
                    w.set("first_move", torch.full_like(w["moves"], -1))
            truncate_scalars(out / "logs", progress["episodes"])
        elif init is not None:
            model = widen_predictor(read_checkpoint(init)["model"], agent, f"init_from={init}")
            fresh_actor = name in profile.fresh_actor_stages
            if fresh_actor:  # re-initialised below, so it may read another input (perception.move_input)
                model = {k: v for k, v in model.items() if not k.startswith(MOVE_POLICY_PARTS)}
            missing, unexpected = agent.load_state_dict(model, strict=not fresh_actor)
            if unexpected or any(not k.startswith(MOVE_POLICY_PARTS) for k in missing):
                raise CheckpointError(f"init_from={init}: its model does not fit this run's (missing "
                                      f"{missing}, unexpected {unexpected})")
            log.info("%s: starting from %s", name, init)
            if fresh_actor:
                agent.reset_move_policy()
                log.info("%s: the move policy and its baseline start afresh (profile.fresh_actor_stages)", name)
        logger = self._logger(out)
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
                window = torch.cat(progress["window"])
                metrics = episode_metrics(window)
                agreement = first_move_agreement(window, SEEN.at(cfg.profile.resolution)) if stage.level in ("L3", "L4") else None
                if agreement is not None:  # L3 and L4, where a move can be needed
                    metrics["table_agreement"] = agreement
                metrics.update({k: v.item() for k, v in learner.losses.items()},
                               episodes_per_second=episodes / (time.time() - start))
                for key, value in metrics.items():
                    if key != "episodes":
                        logger.log_scalar(key, value, step=episodes)
                bar.set_postfix(acc=f"{metrics['accuracy']:.3f}", moves=f"{metrics['moves']:.2f}")
                progress.update(last=metrics, window=[], next_log=progress["next_log"] + profile.log_every)
            if episodes >= progress["next_ckpt"] and learner.idle:  # only between updates: nothing half-used
                progress["seconds"] = time.time() - start
                progress["next_ckpt"] += profile.checkpoint_every
                self._save(out / "checkpoints" / f"episodes_{episodes}.pt", agent, learner, env, progress, meta)
                for old in checkpoints_newest_first(out)[profile.keep_checkpoints:]:
                    old.unlink()
        bar.close()
        progress["seconds"] = time.time() - start
        # a stage acted wholly by the teacher (or by exploration) has no window of its own policy's episodes
        last = progress["last"] or {"accuracy": None, "moves": None, "return": None}
        # no replay in final.pt: the next stage starts its own, and a finished stage is never resumed
        self._save(out / "final.pt", agent, learner, env, progress, meta, replay=False)
        result = {**meta, "episodes": progress["episodes"], "explored_episodes": progress["explored"],
                  "taught_episodes": progress["taught"],
                  "updates": progress["updates"],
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

    def _meta(self, name: str, stage: DictConfig, agent: Agent, init: Path | None) -> dict:
        """What a stage's results must state: who trained, how, and every change of the paper's protocol."""
        cfg, profile = self.cfg, self.cfg.profile
        learned = cfg.policy.name == "learned"
        return {
            "stage": name, "level": stage.level, "seed": int(cfg.seed), "policy": cfg.policy.name,
            "holdout": str(cfg.holdout), "backbone_weights": agent.weights_used, "profile": profile.name,
            "resolution": int(profile.resolution), "framing": str(profile.framing),
            "input_size": int(cfg.perception.input_size),
            "fusion": cfg.perception.fusion, "move_input": str(cfg.perception.move_input),
            "tally_excess": float(cfg.perception.tally_excess),
            "learner": str(profile.learner), "lr": float(cfg.optim.lr),
            "actor_lr": float(cfg.optim.actor_lr or cfg.optim.lr), "alpha": float(stage.alpha),
            "beta": float(stage.beta), "entropy": float(stage.entropy), "parallel_episodes": int(profile.parallel_episodes),
            "episodes_per_update": int(profile.episodes_per_update), "replay_updates": int(profile.replay_updates),
            "init_from": str(init) if init else None,
            "fresh_actor": name in profile.fresh_actor_stages,
            # only the learned move policy is warmed up, and only it explores
            "actor_warmup": int(profile.actor_warmup) if learned and name in profile.fresh_actor_stages else 0,
            "explore": float(profile.explore.get(name, 0.0)) if learned else 0.0,
            "teacher": int(profile.teacher.get(name, 0)) if learned else 0,  # only a learned policy imitates
            "imitation": float(profile.imitation.get(name, 0.0)) if learned else 0.0,
            "imitation_steps": int(profile.imitation_steps) if learned else 0,
            "imitation_ties": str(profile.imitation_ties) if learned else "right",
            "reinforce_weight": float(profile.reinforce_weight.get(name, 1.0)),
            "teacher_seen_pixels": teacher_seen(profile).pixels,  # the teacher's and the imitation targets' floor
            "advantage": str(profile.advantage), "reward": str(profile.reward),
            "prediction_loss": str(profile.prediction_loss), "move_states": str(profile.move_states),
            **where_it_runs(self.device, self.workers), "autocast": bool(cfg.perception.autocast),
        }

    def _logger(self, out: Path):
        from torchrl.record.loggers import get_logger

        backend = self.cfg.logger.backend
        kwargs = {"wandb_kwargs": {"project": "roep", "dir": str(out)}} if backend == "wandb" else {}
        return get_logger(backend, logger_name=str(out), experiment_name="logs", **kwargs)

    def _save(self, path: Path, agent: Agent, learner: Learner, env: ROEPEnv, progress: dict, meta: dict,
              replay: bool = True) -> None:
        plain = {**progress, "window": [w.to_dict() for w in progress["window"]]}  # weights_only-loadable
        save_checkpoint(path, model=agent.state_dict(), **learner.state_dict(replay=replay),
                        rng=rng_state(env.sampler.rng), progress=plain, episodes=progress["episodes"],
                        updates=progress["updates"], meta=meta, config=self.config)
