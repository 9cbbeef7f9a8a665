"""A run's bookkeeping: its directory, checkpoints, resume points, logger and a stage's metadata.

The set-up (roep.experiment) and the stage loop (roep.stage) call these; none of them trains.
"""
from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from roep.checkpoint import (
    RESUME_KEYS,
    check_compatible,
    checkpoints_newest_first,
    first_difference,
    read_checkpoint,
    rng_state,
    save_checkpoint,
)
from roep.config import STAGE_ORDER
from roep.devices import where_it_runs
from roep.errors import CheckpointError, ConfigError
from roep.io import atomic_write_text
from roep.scenes import LEVELS

log = logging.getLogger(__name__)

# settings that do not change how a stage without object pairs trains (holdout_free_from)
TAKE_OVER_IGNORES = ("holdout", "experiment", "run_dir", "outputs", "holdout_free_from", "init_from", "resume",
                     "prune_checkpoints", "evaluate", "test_sets", "logger", "stages", "stage", "acting")


def stage_seed(seed: int, stage: str) -> int:
    """Training seed of a stage's scenes; test seeds (evaluation) live far from these."""
    return 1000 * int(seed) + STAGE_ORDER.index(stage) + 1


def share_of(share: float, episodes: int) -> int:
    """How many of a stage's `episodes` a share of them (learner.teacher, learner.actor_warmup) comes to."""
    return int(round(float(share) * episodes))


def default_run_dir(cfg) -> Path:
    """Where a run goes when run_dir is not set: Hydra's output directory (hydra.run.dir, or
    hydra.sweep.dir/subdir under -m), else outputs/<profile>/<experiment> (no Hydra app, e.g. compose)."""
    from hydra.core.hydra_config import HydraConfig

    if HydraConfig.initialized():
        return Path(HydraConfig.get().runtime.output_dir)
    return Path(cfg.outputs) / str(cfg.profile.name) / str(cfg.experiment)


def check_run_dir(run_dir: Path, stages: list[str], config: dict, resume: bool) -> None:
    """Never overwrite finished work: an existing run continues only with resume=true, and only
    with the settings it was started with."""
    started = [s for s in (run_dir / name for name in stages) if (s / "final.pt").exists() or checkpoints_newest_first(s)]
    if not started:
        return
    if not resume:
        raise ConfigError(f"run_dir={str(run_dir)!r} already holds a run ({started[0].name} started); "
                          "resume=true continues it, or give another run_dir")
    saved = run_dir / "config.yaml"
    if saved.is_file():
        try:
            check_compatible(OmegaConf.to_container(OmegaConf.load(saved)), config, RESUME_KEYS, f"the run in {run_dir}")
        except CheckpointError as exc:
            raise ConfigError(f"resume=true: {exc}") from None


def truncate_scalars(log_dir: Path, last_step: int) -> None:
    """Drop CSV log rows written after the checkpoint we resume from, so none is duplicated."""
    for csv in log_dir.rglob("scalars/*.csv"):
        rows = [r for r in csv.read_text().splitlines() if r and int(r.split(",")[0]) <= last_step]
        atomic_write_text(csv, "".join(f"{r}\n" for r in rows))


def finished(out: Path, resume: bool) -> dict | None:
    """The results of a stage that already ran to its end (resume=true), else None."""
    if not (resume and (out / "results.json").is_file() and (out / "final.pt").is_file()):
        return None
    try:
        read_checkpoint(out / "final.pt")
    except CheckpointError as exc:
        log.warning("%s; training %s again, from its last good checkpoint if one is left", exc, out.name)
        return None
    log.info("%s: finished earlier, kept (%s)", out.name, out / "results.json")
    return json.loads((out / "results.json").read_text())


def resume_point(out: Path, config: dict) -> dict | None:
    """The newest readable checkpoint of a stage whose settings match, skipping damaged ones."""
    for path in checkpoints_newest_first(out):
        try:
            state = read_checkpoint(path)
            check_compatible(state["config"], config, RESUME_KEYS, f"checkpoint {path}")
        except CheckpointError as exc:
            log.warning("%s; falling back to an earlier checkpoint", exc)
            continue
        log.info("%s: resuming from %s (episode %d)", out.name, path, state["episodes"])
        return state
    return None


def take_over(source: Path, out: Path, stage: DictConfig, config: dict, meta_of) -> dict | None:
    """A stage whose scenes hold one object (L1) trains the same whatever pairs are held out: copy
    the finished stage in `source` where it was trained with the same settings, else None. `meta_of()`:
    this stage's meta (it builds an agent, so only once the stage is taken over)."""
    if set(LEVELS[stage.level]) != {"one"}:
        return None
    if not ((source / "results.json").is_file() and (source / "final.pt").is_file()):
        return None
    try:
        state = read_checkpoint(source / "final.pt")
    except CheckpointError as exc:
        log.warning("%s: not taken over (%s)", out.name, exc)
        return None
    source_results = json.loads((source / "results.json").read_text())
    saved = state["config"]
    differs = ("init_from" if source_results.get("init_from") else None) or first_difference(
        {k: v for k, v in saved.items() if k not in TAKE_OVER_IGNORES},
        {k: v for k, v in config.items() if k not in TAKE_OVER_IGNORES}) or first_difference(
        saved.get("stage") or saved.get("stages", {}).get(out.name), OmegaConf.to_container(stage, resolve=True),
        "stage.")
    if differs:
        log.info("%s: trained here, not taken over from %s (it differs in %s)", out.name, source, differs)
        return None
    if (source / "logs").is_dir():
        shutil.copytree(source / "logs", out / "logs", dirs_exist_ok=True)
    meta = {**meta_of(), "taken_over_from": str(source)}
    state.pop("version")
    save_checkpoint(out / "final.pt", **{**state, "config": config, "meta": meta})
    result = {**source_results, **meta, "wall_clock_seconds": 0.0,
              "source_wall_clock_seconds": source_results["wall_clock_seconds"]}
    atomic_write_text(out / "results.json", json.dumps(result, indent=2) + "\n")  # last: marks it finished
    log.info("%s: taken over from %s (one object per scene: the held-out pairs do not change it)", out.name, source)
    return result


def stage_meta(cfg, name: str, stage: DictConfig, agent, init: Path | None, device, workers: int) -> dict:
    """What a stage's results must state: who trained, how, and every change of the paper's protocol."""
    profile, learner = cfg.profile, cfg.learner
    learned = cfg.policy.name == "learned"  # only the learned move policy is warmed up, explores and imitates
    fresh = name in learner.fresh_actor_stages
    return {
        "stage": name, "level": stage.level, "seed": int(cfg.seed), "policy": cfg.policy.name,
        "holdout": str(cfg.holdout), "backbone_weights": agent.weights_used, "profile": profile.name,
        "resolution": int(profile.resolution), "framing": str(profile.framing),
        "input_size": int(cfg.perception.input_size),
        "fusion": cfg.perception.fusion, "move_input": str(cfg.perception.move_input),
        "learner": str(learner.name), "lr": float(profile.lr),
        "actor_lr": float(learner.actor_lr or profile.lr), "alpha": float(stage.alpha),
        "beta": float(stage.beta), "entropy": float(learner.entropy),
        "parallel_episodes": int(profile.parallel_episodes),
        "episodes_per_update": int(profile.episodes_per_update), "replay_updates": int(learner.replay_updates),
        "init_from": str(init) if init else None,
        "fresh_actor": fresh,
        "actor_warmup": share_of(learner.actor_warmup, stage.episodes) if learned and fresh else 0,
        "explore": float(learner.explore.get(name, 0.0)) if learned else 0.0,
        "teacher": share_of(learner.teacher.get(name, 0.0), stage.episodes) if learned else 0,
        "imitation": float(learner.imitation.get(name, 0.0)) if learned else 0.0,
        "reward": str(learner.reward), "prediction_loss": str(learner.prediction_loss),
        **where_it_runs(device, workers), "autocast": bool(cfg.perception.autocast),
    }


def make_logger(backend: str, out: Path):
    """A torchrl logger (csv, tensorboard or wandb) writing into out/logs."""
    from torchrl.record.loggers import get_logger

    kwargs = {"wandb_kwargs": {"project": "roep", "dir": str(out)}} if backend == "wandb" else {}
    return get_logger(backend, logger_name=str(out), experiment_name="logs", **kwargs)


def save_stage(path: Path, agent, learner, env, progress: dict, meta: dict, config: dict, replay: bool = True) -> None:
    """A checkpoint of a stage: model, learner (optimiser, replay), RNG states, counters, settings."""
    plain = {**progress, "window": [w.to_dict() for w in progress["window"]]}  # weights_only-loadable
    save_checkpoint(path, model=agent.state_dict(), **learner.state_dict(replay=replay),
                    rng=rng_state(env.sampler.rng, env.sampler.looks), progress=plain, episodes=progress["episodes"],
                    updates=progress["updates"], meta=meta, config=config)
