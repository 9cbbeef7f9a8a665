"""Stop once the predictor is sure: greedy moves gated by the answer's confidence. Evaluation only.

    python scripts/experiments/sure_stop.py EPISODES C [C ...] -- CHECKPOINT [CHECKPOINT ...]
    e.g. sure_stop.py 1000 1.0 0.99 0.95 0.9 -- outputs/quick/learned-holdout_none-seed0/L4/final.pt

At every step the learned move policy acts by its profile's greedy rule, except where the predictor's
probability of its own answer (from the memory after this view) is at least C: then it stops. C = 1.0
is the rule alone. Hypothesis: the moves where none is needed come where the predictor is already
sure (an absent object with both objects in view), the needed looks where it is not (the query may
hide behind an object). Every (checkpoint, C) plays the same first EPISODES episodes of L2, L3 and
L4 together, on copies of each checkpoint under outputs/sure_stop/ (its own eval.json stays).
"""
import shutil
import sys
from pathlib import Path

import torch
from tensordict.nn import ProbabilisticTensorDictSequential, TensorDictModule

import roep.modules as modules
from roep.evaluation import EvalJob, evaluate_checkpoints
from roep.modules.agent import STOP

NEVER = -1e4  # the logit of a move the gate rules out


class StopWhenSure(torch.nn.Module):
    def __init__(self, sure: float):
        super().__init__()
        self.sure = sure

    def forward(self, move_logits: torch.Tensor, answer_logits: torch.Tensor) -> torch.Tensor:
        sure = answer_logits.softmax(-1).amax(-1, keepdim=True) >= self.sure
        stop_only = torch.full_like(move_logits, NEVER)
        stop_only[..., STOP] = 0.0
        return torch.where(sure, stop_only, move_logits)


def main(argv: list[str]) -> int:
    if "--" not in argv or argv.index("--") < 2 or argv.index("--") == len(argv) - 1:
        print(__doc__, file=sys.stderr)
        return 2
    cut = argv.index("--")
    episodes, levels, checkpoints = int(argv[0]), [float(c) for c in argv[1:cut]], [Path(c) for c in argv[cut + 1:]]
    for c in checkpoints:
        if not c.is_file():
            print(f"error: no checkpoint {c}", file=sys.stderr)
            return 2
    runs = [(c, sure) for c in checkpoints for sure in levels]
    gates = iter(sure for _, sure in runs)  # evaluate_checkpoints builds one mover per job, in job order
    learned_mover = modules.mover

    def gated_mover(policy, agent, seen):
        actor = learned_mover(policy, agent, seen)
        head, distribution = actor[0], actor[-1]
        gate = TensorDictModule(StopWhenSure(next(gates)), in_keys=["move_logits", "answer_logits"],
                                out_keys=["move_logits"])
        return ProbabilisticTensorDictSequential(head, gate, distribution)

    modules.mover = gated_mover
    jobs = []
    for i, (checkpoint, sure) in enumerate(runs):
        copy = Path("outputs/sure_stop") / f"e{episodes}" / f"{i}-c{round(1000 * sure)}" / "final.pt"
        copy.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(checkpoint, copy)
        jobs.append(EvalJob(copy, ["L2", "L3", "L4"]))
    reports = evaluate_checkpoints(jobs, episodes=episodes, progress=False)
    print("| checkpoint | C | L2 acc / moves | L3 | L4 | L2 moves where none is needed | L4 | L3 table_agreement | L4 |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for (checkpoint, sure), (report, _) in zip(runs, reports):
        t = report["test_sets"]
        cells = [f"{100 * t[n]['accuracy']:.1f} / {t[n]['moves']:.2f}" for n in ("L2", "L3", "L4")]
        cells += [f"{t[n]['moves_no_move_needed']:.2f}" for n in ("L2", "L4")]
        cells += [f"{t[n]['table_agreement']:.3f}" for n in ("L3", "L4")]
        print(f"| {checkpoint} | {sure} | " + " | ".join(cells) + " |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
