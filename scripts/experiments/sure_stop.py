"""Stop once the predictor is sure (profile.stop_when_sure) at several values side by side. Evaluation only.

    python scripts/experiments/sure_stop.py [--validation] EPISODES C [C ...] -- CHECKPOINT [CHECKPOINT ...]
    e.g. sure_stop.py 1000 1.0 0.99 0.95 0.9 -- outputs/quick/learned-holdout_none-seed0/L4/final.pt

At every step the learned move policy acts by its profile's greedy rule, except where the predictor's
probability of its own answer (from the memory after this view) is above C: then it stops. C = 1.0
is the rule alone. Hypothesis: the moves where none is needed come where the predictor is already
sure (an absent object with both objects in view), the needed looks where it is not (the query may
hide behind an object). Every (checkpoint, C) plays the same first EPISODES episodes of L2, L3 and
L4 together (--validation: of L2-validation, L3-validation and L4-validation, the sets to choose C on),
on copies of each checkpoint under outputs/sure_stop/e<EPISODES>[-validation]/ (its own eval.json
stays), each copy's eval.json recording its C.
"""
import shutil
import sys
from pathlib import Path

import roep.evaluation as evaluation
from roep.evaluation import EvalJob, evaluate_checkpoints


def main(argv: list[str]) -> int:
    validation = bool(argv) and argv[0] == "--validation"
    argv = argv[1:] if validation else argv
    sets = [f"{level}-validation" if validation else level for level in ("L2", "L3", "L4")]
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
    gates = iter(sure for _, sure in runs)  # evaluate_checkpoints loads one agent per job, in job order
    load_agent = evaluation.load_agent
    evaluation.load_agent = lambda checkpoint, device, autocast, **acting: load_agent(
        checkpoint, device, autocast, **{**acting, "stop_when_sure": next(gates)})
    # each copy named by its run's directory and the two above it (outputs/irrl/seed0/quick -> irrl_seed0_quick)
    names = {c: "_".join(c.resolve().parent.parent.parts[-3:]) for c in checkpoints}
    if len(set(names.values())) < len(names):
        print(f"error: two checkpoints would share a copy's name: {sorted(names.values())}", file=sys.stderr)
        return 2
    jobs = []
    for checkpoint, sure in runs:
        copy = (Path("outputs/sure_stop") / f"e{episodes}{'-validation' if validation else ''}"
                / f"{names[checkpoint]}-c{sure}" / "final.pt")
        copy.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(checkpoint, copy)
        jobs.append(EvalJob(copy, sets))
    reports = evaluate_checkpoints(jobs, episodes=episodes, progress=False)
    l2, l3, l4 = sets
    print(f"| checkpoint | C | {l2} acc / moves | {l3} | {l4} | {l2} moves where none is needed | {l4} "
          f"| {l3} table_agreement | {l4} |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for (checkpoint, sure), (report, _) in zip(runs, reports):
        t = report["test_sets"]
        cells = [f"{100 * t[n]['accuracy']:.1f} / {t[n]['moves']:.2f}" for n in sets]
        cells += [f"{t[n]['moves_no_move_needed']:.2f}" for n in (l2, l4)]
        cells += [f"{t[n]['table_agreement']:.3f}" for n in (l3, l4)]
        print(f"| {checkpoint} | {sure} | " + " | ".join(cells) + " |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
