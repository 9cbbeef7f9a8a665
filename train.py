"""Train the ROEP agent: the curriculum L1 -> L4, or one stage with +stage=Lx.

    python train.py                          # the quick CPU profile, whole curriculum
    python train.py profile=smoke            # seconds, to try the pipeline
    python train.py +stage=L3                # one stage, from this experiment's L2 model
    python train.py -m holdout=21,42 seed=0,1,2
"""
from __future__ import annotations

import sys

import hydra
from omegaconf import DictConfig

from roep.cli import TRAIN_CHOICES, check_argv
from roep.config import TrainConfig, register, validate
from roep.errors import UsageError

register()


@hydra.main(config_path="conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    from roep.experiment import Experiment

    try:
        experiment = Experiment(cfg)
    except UsageError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    experiment.run()


if __name__ == "__main__":
    check_argv(TrainConfig, "config", validate, TRAIN_CHOICES)
    main()
