"""The table of scripts/experiments/side_by_side.sh: per seed and option, the final (L4) model on L2, L3, L4.

    python scripts/experiments/side_by_side_table.py [NAME ...]     (default: every option found)

ROEP_SIDE_OUT=DIR reads the options side_by_side.sh put there.
"""
import json
import os
import sys
from pathlib import Path

root = Path(__file__).resolve().parents[2]
out = root / os.environ.get("ROEP_SIDE_OUT", "outputs/irrl")
rows = []
names = sys.argv[1:] or sorted({d.name for d in out.glob("seed*/*") if d.name != "L12"})
for seed in sorted({int(d.name[4:]) for d in out.glob("seed*")}):
    for name in names:
        rd = out / f"seed{seed}" / name
        if not rd.is_dir():
            continue
        cells = [f"seed {seed}", name]
        for stage in ("L3", "L4"):
            r = rd / stage / "results.json"
            cells.append(f"{json.loads(r.read_text())['train_moves']:.2f}" if r.is_file() else "-")
        e = rd / "L4" / "eval.json"
        if e.is_file():
            t = json.loads(e.read_text())["test_sets"]
            for name in ("L2", "L3", "L4"):
                cells.append(f"{100 * t[name]['accuracy']:.1f} / {t[name]['moves']:.2f}")
            l4 = t["L4"]
            fmt = lambda v: "-" if v is None else f"{v:.2f}"
            cells += [fmt(l4["table_agreement"]), fmt(l4["best_side_share"]), fmt(l4["moves_no_move_needed"])]
        rows.append(cells)
head = ["seed", "option", "L3 train moves", "L4 train moves", "L2 acc / moves", "L3 acc / moves", "L4 acc / moves",
        "L4 table_agreement", "L4 best_side_share", "L4 moves_no_move_needed"]
print("| " + " | ".join(head) + " |")
print("|" + " --- |" * len(head))
for r in rows:
    print("| " + " | ".join(r + [""] * (len(head) - len(r))) + " |")
