"""Compare settings side by side over seeds, on the same test episodes; or two reproductions' figures.

    python -m roep.compare runs DIR [DIR ...] [--stage L4] [--csv FILE]
    python -m roep.compare summaries RESULTS_DIR OTHER_RESULTS_DIR

`runs`: every evaluated run under the directories, e.g. the sweep
`python train.py -m learner=paper,ours seed=0,1,2 outputs=outputs/cmp`, whose runs Hydra puts in
outputs/cmp/<profile>/learner=<value>/learned-holdout_none-seed<N>/ (conf/config.yaml). A setting is a
run's folder with its seed left out; each setting's row gives per test set the mean and standard
deviation over its seeds of accuracy (%) and moves, then the reasoning table's agreement, and each
seed's own figures. Test sets are fixed by their seeds (roep.scenes.testsets) and a stage's training
scenes by the run's seed, so two settings at one seed saw the same scenes and answered the same test
episodes; runs evaluated on other episode counts are refused.

`summaries`: whether two reproductions' summary.json give the same figures, every value compared
exactly but the times in its meta (a rerun takes its own); exits 1 naming each value that differs.
"""
from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

SEED = re.compile(r"-seed(\d+)$")
TIMES = {"runs", "total_training_seconds", "total_evaluation_seconds", "total_run_seconds",
         "this_invocation_seconds", "wall_clock_seconds", "invocations"}  # summary meta keys a rerun changes


def evaluated_runs(roots: list[Path], stage: str = "L4"):
    """One row per evaluated run (its `stage`'s eval.json) under the roots: setting, seed, and per test
    set its figures (a pandas DataFrame, one row per run and test set)."""
    import pandas as pd

    rows = []
    for root in roots:
        for path in sorted(root.rglob(f"{stage}/eval.json")):
            run = path.parent.parent
            report = json.loads(path.read_text())
            if run == root:  # a run directory named itself: its setting is its path less the seed
                setting = str(run.with_name(SEED.sub("", run.name)))
            else:
                setting = str(run.relative_to(root).with_name(SEED.sub("", run.name)))
                setting = setting if len(roots) == 1 else f"{root}/{setting}"
            for name, cell in report["test_sets"].items():
                rows.append({"setting": setting, "seed": report["seed"],
                             "test_set": name, "episodes": report["test_episodes"],
                             "accuracy": 100 * cell["accuracy"], "moves": cell["moves"],
                             "table_agreement": cell.get("table_agreement")})
    return pd.DataFrame(rows)


def side_by_side(runs):
    """Per setting and test set: mean and sd over seeds of accuracy and moves, the mean table agreement,
    the seeds, and each seed's "accuracy / moves"."""
    import pandas as pd

    rows = []
    for (setting, name), group in runs.groupby(["setting", "test_set"], sort=False):
        group = group.sort_values("seed")
        row = {"setting": setting, "test_set": name, "seeds": len(group),
               "accuracy": group["accuracy"].mean(), "accuracy_sd": group["accuracy"].std(ddof=0),
               "moves": group["moves"].mean(), "moves_sd": group["moves"].std(ddof=0),
               "table_agreement": group["table_agreement"].mean()}
        row.update({f"seed {s}": f"{a:.2f} / {m:.3f}" for s, a, m in zip(group["seed"], group["accuracy"], group["moves"])})
        rows.append(row)
    return pd.DataFrame(rows)


def leaves(value, path=()):
    """(path, value) of every leaf of a JSON value."""
    if isinstance(value, dict):
        for key, item in value.items():
            yield from leaves(item, (*path, str(key)))
    elif isinstance(value, list):
        for i, item in enumerate(value):
            yield from leaves(item, (*path, str(i)))
    else:
        yield path, value


def summary_figures(directory: Path) -> dict[tuple, object]:
    """Every value of a reproduction's summary.json but the times in its meta."""
    file = directory / "summary.json"
    if not file.is_file():
        raise ValueError(f"{file} does not exist; give a reproduction's results directory (e.g. results/quick)")
    summary = json.loads(file.read_text())
    summary["meta"] = {k: v for k, v in summary.get("meta", {}).items() if k not in TIMES}
    return dict(leaves(summary))


def compare_summaries(a: Path, b: Path) -> tuple[list[str], int]:
    """The lines naming each value that differs, and how many values there are."""
    first, second = summary_figures(a), summary_figures(b)
    paths = sorted(first.keys() | second.keys())
    return [f"{'/'.join(p)}: {first.get(p, 'absent')!r} != {second.get(p, 'absent')!r}"
            for p in paths if first.get(p, "absent") != second.get(p, "absent")], len(paths)


def main(argv=None) -> int:
    import pandas as pd

    from roep.io import atomic_path

    parser = argparse.ArgumentParser(prog="python -m roep.compare", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    runs = commands.add_parser("runs", help="settings side by side over seeds")
    runs.add_argument("dirs", nargs="+", type=Path)
    runs.add_argument("--stage", default="L4", help="the stage whose eval.json is read (default L4, the final model)")
    runs.add_argument("--csv", type=Path, help="also write the table here")
    summaries = commands.add_parser("summaries", help="two reproductions' figures, value for value")
    summaries.add_argument("dirs", nargs=2, type=Path)
    args = parser.parse_args(argv)
    if args.command == "summaries":
        try:
            differ, count = compare_summaries(*args.dirs)
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        print("\n".join(differ) if differ else f"same figures: all {count} values agree (meta's times left out)")
        if differ:
            print(f"{len(differ)} of {count} values differ")
        return 1 if differ else 0
    missing = [d for d in args.dirs if not d.is_dir()]
    if missing:
        print(f"error: {missing[0]} is not a directory; give the outputs of the runs to compare", file=sys.stderr)
        return 2
    table = evaluated_runs(args.dirs, args.stage)
    if table.empty:
        print(f"error: no evaluated run ({args.stage}/eval.json) under {', '.join(map(str, args.dirs))}", file=sys.stderr)
        return 2
    counts = table.groupby("test_set")["episodes"].unique()
    mixed = {name: list(values) for name, values in counts.items() if len(values) > 1}
    if mixed:
        name = next(iter(mixed))
        print(f"error: {name} was evaluated on {' and '.join(map(str, mixed[name]))} episodes by different runs: "
              "not the same episodes; evaluate them alike (evaluate.py episodes=N)", file=sys.stderr)
        return 2
    result = side_by_side(table)
    pd.set_option("display.width", 250)
    print(result.round(3).to_string(index=False))
    if args.csv:
        args.csv.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(args.csv) as tmp:
            result.to_csv(tmp, index=False)
        print(f"wrote {args.csv}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
