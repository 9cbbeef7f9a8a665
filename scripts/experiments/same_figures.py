"""Whether two reproductions' summary.json give the same figures: every value of the tables, the
breakdowns and the reasoning metrics compared exactly; `meta`'s times (per-run seconds, their totals,
the wall clock and its invocations) are left out, since a rerun takes its own time.

    python scripts/experiments/same_figures.py results/quick OTHER_RESULTS_DIR

Prints each value that differs (its path in the summary, both values) and exits 1, or says how many
values agree and exits 0. A rerun of the committed code from scratch should print no difference:
a run's tensors do not depend on its thread count or on the runs beside it (tests/test_reproduce.py).
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

TIMES = {"runs", "total_training_seconds", "total_evaluation_seconds", "total_run_seconds",
         "this_invocation_seconds", "wall_clock_seconds", "invocations"}  # meta keys a rerun changes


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


def figures(directory: Path) -> dict[tuple, object]:
    file = directory / "summary.json"
    if not file.is_file():
        raise SystemExit(f"error: {file} does not exist; pass a reproduction's results directory (e.g. results/quick)")
    summary = json.loads(file.read_text())
    summary["meta"] = {k: v for k, v in summary.get("meta", {}).items() if k not in TIMES}
    return dict(leaves(summary))


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print("usage: python scripts/experiments/same_figures.py RESULTS_DIR OTHER_RESULTS_DIR", file=sys.stderr)
        return 2
    a, b = (figures(Path(d)) for d in argv)
    paths = sorted(a.keys() | b.keys())
    pairs = ((path, a.get(path, "absent"), b.get(path, "absent")) for path in paths)
    differ = [(path, x, y) for path, x, y in pairs if x != y]
    for path, x, y in differ:
        print(f"{'/'.join(path)}: {x!r} != {y!r}")
    if differ:
        print(f"{len(differ)} of {len(paths)} values differ")
        return 1
    print(f"same figures: all {len(a)} values agree (meta's times left out)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
