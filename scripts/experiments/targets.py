"""Issue 13's and 14's targets against a reproduction's summary.json: each target, what the summary
says, and whether it holds.

    python scripts/experiments/targets.py [RESULTS_DIR ...]      (default: results/quick)

Several directories print side by side (e.g. results/quick and a candidate's). The figures are the
ones README's tables show: the final models' mean over seeds, each seed's L4, the baselines' single
runs, the held-out pairs' mean, and the run times in `meta`. The speed target (`python -m roep.bench`,
env_over_render >= 0.8) is not in a summary and is not checked here.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import pandas as pd

MINUTES = 60.0


def _cell(summary: dict, *keys):
    for key in keys:
        summary = summary.get(key) if isinstance(summary, dict) else None
    return summary


def targets(summary: dict) -> list[tuple[str, str, bool | None]]:
    """(target, measured, holds) for every target a summary can decide; holds is None where the
    summary lacks the figure."""
    final = summary["stages"]["Final"]
    base = summary["baselines"]
    rows = []

    def at_least(name, value, bound, fmt="{:.2f}"):
        rows.append((name, "missing" if value is None else fmt.format(value), None if value is None else value >= bound))

    def acc(row, test_set):
        value = _cell(row, test_set, "accuracy")
        return None if value is None else 100 * value

    def pair(a, b, sep):
        return "missing" if a is None or b is None else f"{a:.2f}{sep}{b:.2f}"

    for test_set, bound, low, high in (("L4", 96.0, 0.0, 1.0), ("L3", 95.0, 0.5, 1.6), ("L2", 96.0, 0.0, 0.2)):
        a, m = acc(final, test_set), _cell(final, test_set, "moves")
        holds = None if a is None or m is None else a >= bound and low <= m <= high
        rows.append((f"14: final {test_set} >= {bound} with {low}-{high} moves", pair(a, m, " / "), holds))
    seeds = _cell(final, "L4", "seeds") or {}
    for seed, figures in sorted(seeds.items()):
        a, m = 100 * figures["accuracy"], figures["moves"]
        rows.append((f"14: seed {seed} L4 >= 94 with 0.3-1.5 moves", f"{a:.2f} / {m:.2f}", a >= 94 and 0.3 <= m <= 1.5))
    at_least("14: L4 table_agreement >= 0.90", _cell(final, "L4", "table_agreement"), 0.90, "{:.3f}")
    at_least("14: L4 best_side_share >= 0.85", _cell(final, "L4", "best_side_share"), 0.85, "{:.3f}")
    for holdout, bound in (("21", 90.0), ("42", 85.0)):
        at_least(f"14: holdout {holdout} L3-holdout >= {bound}", acc(summary.get("generalization", {}).get(holdout, {}), "L3-holdout"), bound)
    at_least("13: passive L1 >= 99.0", acc(base.get("passive", {}), "L1"), 99.0)
    at_least("13: passive L2 >= 97.0", acc(base.get("passive", {}), "L2"), 97.0)
    at_least("13: exhaustive L3 >= 97.0", acc(base.get("exhaustive", {}), "L3"), 97.0)
    at_least("13: exhaustive L4 >= 97.5", acc(base.get("exhaustive", {}), "L4"), 97.5)
    for test_set in ("L3", "L4"):
        oracle, exhaustive = acc(base.get("oracle", {}), test_set), acc(base.get("exhaustive", {}), test_set)
        holds = None if oracle is None or exhaustive is None else oracle >= exhaustive
        rows.append((f"13: oracle {test_set} >= exhaustive", pair(oracle, exhaustive, " vs "), holds))
    moves = _cell(base, "oracle", "L3", "moves")
    rows.append(("13: oracle L3 moves <= about 1.2", "missing" if moves is None else f"{moves:.2f}",
                 None if moves is None else moves <= 1.2))
    cells = _cell(final, "L2", "breakdown", "by_category_label") or {}
    worst = min((100 * c["accuracy"], name) for name, c in cells.items()) if cells else None
    rows.append(("13: every final L2 category x label cell >= 93", "missing" if worst is None else f"{worst[0]:.1f} ({worst[1]})",
                 None if worst is None else worst[0] >= 93.0))
    runs = summary["meta"].get("runs", {})
    curricula = {name: r["training_seconds"] for name, r in runs.items() if name.startswith("learned-")}
    if curricula:
        slowest = max(curricula, key=curricula.get)
        rows.append(("13/14: each curriculum's training <= 30 min",
                     f"{curricula[slowest] / MINUTES:.1f} min at most ({slowest})", curricula[slowest] <= 30 * MINUTES))
    wall = summary["meta"].get("wall_clock_seconds")
    rows.append(("13/14: whole reproduction <= 4 h (wall clock, all invocations)",
                 "missing" if wall is None else f"{wall / 3600:.2f} h over {len(summary['meta'].get('invocations', []))} invocations",
                 None if wall is None else wall <= 4 * 3600))
    return rows


def main(argv: list[str]) -> int:
    directories = [Path(d) for d in (argv or ["results/quick"])]
    tables = []
    for directory in directories:
        path = directory / "summary.json"
        if not path.is_file():
            print(f"error: no {path} (a directory that ./reproduce.sh wrote, e.g. results/quick)", file=sys.stderr)
            return 2
        frame = pd.DataFrame(targets(json.loads(path.read_text())), columns=["target", str(directory), "holds"])
        frame["holds"] = frame["holds"].map({True: "yes", False: "NO", None: "?"})
        tables.append(frame.set_index("target").rename(columns={"holds": f"holds ({directory})"}))
    print(pd.concat(tables, axis=1).to_string())
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
