"""Evaluate a trained model on the fixed test sets; writes eval.json beside its checkpoint.

    python evaluate.py checkpoint=outputs/quick/learned-holdout_none-seed0
    python evaluate.py checkpoint=outputs/quick/learned-holdout_none-seed0/L2/final.pt test_sets=[L2,L3]
    python evaluate.py checkpoint=... mover=oracle          # the oracle's moves: eval_oracle.json
    python evaluate.py checkpoint=... greedy_moves=argmax tag=argmax   # acting otherwise: eval_argmax.json
"""
from __future__ import annotations

import sys

import hydra
from omegaconf import DictConfig, OmegaConf

from roep.cli import check_argv
from roep.config import EvaluateConfig, register, validate_evaluation
from roep.errors import UsageError
from roep.choices import ACTING_DEFAULTS, POLICIES

register()


@hydra.main(config_path="conf", config_name="evaluate", version_base="1.3")
def main(cfg: DictConfig) -> None:
    from roep.evaluation import evaluate_checkpoint
    from roep.metrics import worst_cells
    from roep.modules.policies import Seen

    test_sets = OmegaConf.to_container(cfg.test_sets) if cfg.test_sets is not None else None
    try:  # every check runs before the first frame is rendered
        checkpoint = validate_evaluation(cfg)
        report, out = evaluate_checkpoint(checkpoint, test_sets, cfg.episodes, cfg.mover, cfg.batch,
                                          seen=Seen(cfg.seen_share, cfg.seen_pixels, cfg.seen_of_largest), device=cfg.device, workers=cfg.workers,
                                          autocast=cfg.autocast, tag=cfg.tag, **{key: cfg[key] for key in ACTING_DEFAULTS})
    except UsageError as exc:  # a bad value, or a checkpoint that is damaged, unsafe or foreign
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    for name, r in report["test_sets"].items():
        lo, hi = r["accuracy_ci95"]
        print(f"{name:12s} accuracy {100 * r['accuracy']:5.1f}% [{100 * lo:.1f}, {100 * hi:.1f}]  "
              f"moves {r['moves']:.2f}  return {r['return']:.3f}  ({r['episodes']} episodes)")
        print(f"{'':12s} worst: {', '.join(worst_cells(r['breakdown'])) or 'no cell of 20 episodes'}")
    print(f"on {report['device']} ({report['device_name']}), {report['render_workers']} render worker(s); wrote {out}")


if __name__ == "__main__":
    check_argv(EvaluateConfig, "evaluate", validate_evaluation, {"mover": POLICIES}, groups=())
    main()
