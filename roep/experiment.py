"""One experiment: a curriculum (or one stage) of one policy, seed and holdout draw.

    Experiment(cfg).run()

Set-up chain: validate the config (cheap, before anything renders) -> the stages to train and where
the first starts from -> the run directory (never overwriting finished work) -> for each stage:
kept if finished, taken over from the holdout-free run (L1), else trained (roep.stage) -> the
evaluation of the last stage's model. run_dir defaults to Hydra's output directory (hydra.run.dir,
or hydra.sweep.dir/subdir under -m); each stage writes into run_dir/<stage>/ (roep.stage).
"""
from __future__ import annotations

import logging
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf

from roep.bookkeeping import check_run_dir, default_run_dir, finished, stage_meta, take_over
from roep.checkpoint import MODEL_KEYS, MOVE_POLICY_KEYS, check_compatible, read_checkpoint
from roep.choices import ACTING_DEFAULTS
from roep.config import STAGE_ORDER, validate
from roep.devices import resolve_device, resolve_workers
from roep.env import camera_settings
from roep.env.workers import make_renderer
from roep.errors import CheckpointError, ConfigError
from roep.io import atomic_write_text
from roep.stage import build_agent, train_stage

log = logging.getLogger(__name__)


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
        self.device = resolve_device(cfg.device)
        self.workers = resolve_workers(cfg.env.workers)
        check_run_dir(self.run_dir, [name for name, _ in self.stages], self.config, cfg.resume)
        if self.init_from is not None:
            self._check_init_from()
        self._renderer = None

    def _check_init_from(self) -> None:
        keys = MODEL_KEYS
        if self.stages[0][0] in self.cfg.learner.fresh_actor_stages:  # its move policy starts afresh anyway
            keys = tuple(k for k in MODEL_KEYS if k not in MOVE_POLICY_KEYS)
        try:
            check_compatible(read_checkpoint(self.init_from)["config"], self.config, keys, f"init_from={self.init_from}")
        except CheckpointError as exc:
            raise ConfigError(str(exc)) from None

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

    def run(self) -> list[dict]:
        if self.cfg.deterministic:
            torch.use_deterministic_algorithms(True)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        if not (self.run_dir / "config.yaml").is_file() or not self.cfg.resume:
            atomic_write_text(self.run_dir / "config.yaml", OmegaConf.to_yaml(self.config))
        results, init = [], self.init_from
        for name, stage in self.stages:
            out = self.run_dir / name
            results.append(finished(out, self.cfg.resume) or self.take_over(name, stage, init)
                           or train_stage(self.cfg, self.config, name, stage, out, init, self.renderer, self.device,
                                          self.workers))
            init = out / "final.pt"
        if self.cfg.evaluate:
            self.evaluate(init)
        return results

    def take_over(self, name: str, stage: DictConfig, init: Path | None) -> dict | None:
        """With holdout != none, a first stage of one object per scene (L1) is taken over from the run in
        holdout_free_from (by default this seed's holdout=none run) where it finished with the same settings."""
        cfg = self.cfg
        if str(cfg.holdout) == "none" or not cfg.holdout_free_from or init is not None:
            return None
        def meta() -> dict:
            return stage_meta(cfg, name, stage, build_agent(cfg, self.device), None, self.device, self.workers)

        return take_over(Path(cfg.holdout_free_from) / name, self.run_dir / name, stage, self.config, meta)

    def evaluate(self, final: Path) -> None:
        from roep.evaluation import eval_path, evaluate_checkpoint, is_fresh

        done = eval_path(final, None)
        acting = {key: self.cfg.acting[key] for key in ACTING_DEFAULTS}
        if self.cfg.resume and is_fresh(done, final, acting):
            log.info("evaluation of %s: kept (%s)", final, done)
            return
        test_sets = list(self.cfg.test_sets) if self.cfg.test_sets else None
        report, out = evaluate_checkpoint(final, test_sets, device=self.device, workers=self.workers, **acting)
        summary = ", ".join(f"{k} {100 * v['accuracy']:.1f}% / {v['moves']:.2f} moves"
                            for k, v in report["test_sets"].items())
        log.info("evaluated %s: %s -> %s", final, summary, out)
