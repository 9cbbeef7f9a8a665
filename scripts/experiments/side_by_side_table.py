"""The table of scripts/experiments/side_by_side.sh: per seed and option, the final (L4) model on L2, L3, L4,
then each option's mean over its evaluated seeds, with the gate each was evaluated by (stop_when_sure, from
its eval.json: an arm evaluated before the profile's gate changed keeps its old one; sure_stop.py plays
any arm at another).

    python scripts/experiments/side_by_side_table.py [NAME ...] [--summary RESULTS_DIR]
    (default: every option found)

ROEP_SIDE_OUT=DIR reads the options side_by_side.sh put there. --summary adds a reproduction's own
final models as the option "summary:RESULTS_DIR" (from its summary.json: each seed's accuracy and
moves; the reasoning figures only as its mean over seeds), the control of an arm trained like them.
"""
import json
import os
import sys
from pathlib import Path

import pandas as pd

root = Path(__file__).resolve().parents[2]
out = root / os.environ.get("ROEP_SIDE_OUT", "outputs/irrl")
SETS = ("L2", "L3", "L4")
REASONING = [("L2", "table_agreement"), ("L2", "moves_no_move_needed"), ("L4", "table_agreement"),
             ("L4", "best_side_share"), ("L4", "moves_no_move_needed")]


def row(seed: int, name: str, rd: Path) -> dict:
    r = {"seed": seed, "option": name}
    for stage in ("L3", "L4"):
        results = rd / stage / "results.json"
        r[f"{stage} train moves"] = json.loads(results.read_text())["train_moves"] if results.is_file() else None
    e = rd / "L4" / "eval.json"
    if e.is_file():
        report = json.loads(e.read_text())
        r["gate"], t = report.get("stop_when_sure"), report["test_sets"]
        for s in SETS:
            r[f"{s} acc"], r[f"{s} moves"] = 100 * t[s]["accuracy"], t[s]["moves"]
        for s, key in REASONING:
            r[f"{s} {key}"] = t[s][key]
    return r


def summary_rows(results: Path) -> tuple[list[dict], dict]:
    """Each seed's row of a reproduction's final models, and its mean over seeds with the reasoning figures."""
    path = results / "summary.json"
    if not path.is_file():
        sys.exit(f"error: --summary {results}: no {path}")
    summary = json.loads(path.read_text())
    final, seeds = summary["stages"]["Final"], list(summary["stages"]["Final"]["L4"]["seeds"])
    shared = {"option": f"summary:{results}", "gate": summary["meta"]["stop_when_sure"]}

    def figures(cell) -> dict:  # cell(test set) -> {accuracy, moves}
        return {k: v for s in SETS for k, v in ((f"{s} acc", 100 * cell(s)["accuracy"]), (f"{s} moves", cell(s)["moves"]))}

    rows = [{"seed": f"seed {seed}", **shared, **figures(lambda s: final[s]["seeds"][seed])} for seed in seeds]
    mean = {"seed": "mean of " + ",".join(seeds), **shared, **figures(lambda s: final[s]),
            **{f"{s} {key}": final[s][key] for s, key in REASONING}}
    return rows, mean


args = sys.argv[1:]
control = None
if "--summary" in args:
    at = args.index("--summary")
    if at + 1 >= len(args):
        sys.exit("error: --summary needs a results directory, e.g. --summary results/quick")
    control = summary_rows(Path(args[at + 1]))
    del args[at:at + 2]
names = args or sorted({d.name for d in out.glob("seed*/*") if d.name != "L12"})
seeds = sorted(int(d.name[4:]) for d in out.glob("seed*"))
table = pd.DataFrame([row(seed, name, out / f"seed{seed}" / name) for seed in seeds for name in names
                      if (out / f"seed{seed}" / name).is_dir()])
if table.empty:
    sys.exit(f"error: no runs of {', '.join(names)} under {out}")
done = table.dropna(subset=["L4 acc"]) if "L4 acc" in table else table.iloc[:0]  # evaluated runs only
mean = done.groupby("option", sort=False).mean(numeric_only=True).reset_index()
mean["seed"] = "mean of " + done.groupby("option", sort=False)["seed"].apply(
    lambda s: ",".join(map(str, s))).values
table = pd.concat([table.astype({"seed": str}).assign(seed=lambda d: "seed " + d["seed"]), mean])
if control is not None:
    seed_rows, control_mean = control
    table = pd.concat([table, pd.DataFrame([*seed_rows, control_mean])])
fmt = lambda v, digits=2: "-" if pd.isna(v) else f"{v:.{digits}f}"
head = ["seed", "option", "gate", "L3 train moves", "L4 train moves"] + [f"{s} acc / moves" for s in SETS] + \
    [f"{s} {key}" for s, key in REASONING]
print("| " + " | ".join(head) + " |")
print("|" + " --- |" * len(head))
for _, r in table.iterrows():
    cells = [r["seed"], r["option"], fmt(r.get("gate"), 3), fmt(r.get("L3 train moves")), fmt(r.get("L4 train moves"))]
    cells += [f"{fmt(r.get(f'{s} acc'))} / {fmt(r.get(f'{s} moves'))}" for s in SETS]
    cells += [fmt(r.get(f"{s} {key}")) for s, key in REASONING]
    print("| " + " | ".join(cells) + " |")
gates = done.groupby("option", sort=False)["gate"].unique() if "gate" in done else pd.Series(dtype=object)
if len({g for values in gates for g in values}) > 1:
    print("\nnote: evaluated with different gates (stop_when_sure): "
          + "; ".join(f"{name} {', '.join(map(str, values))}" for name, values in gates.items()), file=sys.stderr)
