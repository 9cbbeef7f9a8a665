"""Greedy moves by a threshold on p(move) = p(left) + p(right): stop unless it exceeds t, then the
likelier side (profile.greedy_moves=move_or_stop is t = 0.5). Evaluation only, on copies of each
checkpoint (so its own eval.json stays), on the first EPISODES episodes of L2, L3 and L4:

    python scripts/experiments/greedy_threshold.py EPISODES T [T ...] -- CHECKPOINT [CHECKPOINT ...]
    e.g. greedy_threshold.py 1000 0.35 0.5 0.65 0.8 -- outputs/quick/learned-holdout_none-seed{0,1,2}/L4/final.pt

Copies go to outputs/greedy_threshold/t<100 t>-e<EPISODES>/<i>/final.pt (i: the checkpoint's place).
"""
import shutil
import sys
from pathlib import Path

import torch

import roep.modules.agent as agent_module
from roep.evaluation import EvalJob, evaluate_checkpoints
from roep.modules.agent import STOP, MaskedCategorical


def thresholded(t: float) -> type:
    class MoveAbove(MaskedCategorical):
        @property
        def mode(self) -> torch.Tensor:
            probs = self.probs
            moving = probs[..., :STOP]
            return torch.where(moving.sum(-1) > t, moving.argmax(-1), STOP)
    return MoveAbove


def main(argv: list[str]) -> int:
    if "--" not in argv or argv.index("--") < 2 or argv.index("--") == len(argv) - 1:
        print(__doc__, file=sys.stderr)
        return 2
    cut = argv.index("--")
    episodes, thresholds, checkpoints = int(argv[0]), [float(t) for t in argv[1:cut]], [Path(c) for c in argv[cut + 1:]]
    for c in checkpoints:
        if not c.is_file():
            print(f"error: no checkpoint {c}", file=sys.stderr)
            return 2
    for t in thresholds:
        agent_module.GREEDY["move_or_stop"] = thresholded(t)  # the rule load_agent builds the distribution from
        jobs = []
        for i, checkpoint in enumerate(checkpoints):
            copy = Path("outputs/greedy_threshold") / f"t{round(100 * t)}-e{episodes}" / str(i) / "final.pt"
            copy.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(checkpoint, copy)
            jobs.append(EvalJob(copy, ["L2", "L3", "L4"]))
        for report, path in evaluate_checkpoints(jobs, episodes=episodes, greedy_moves="move_or_stop", progress=False):
            cells = {k: (round(100 * v["accuracy"], 1), round(v["moves"], 2), round(v["table_agreement"], 3),
                         round(v["moves_no_move_needed"], 2)) for k, v in report["test_sets"].items()}
            print(f"t={t} {path}: acc %, moves, table_agreement, moves where none is needed: {cells}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
