"""The table of scripts/experiments/perception_side_by_side.sh: per seed and option, Model_L2 on L1
and L2 and the passive baseline on L1-L4, with the L2 cells where perception fails.

    python scripts/experiments/perception_side_by_side_table.py [OUTPUTS ...]   (default: outputs)
"""
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CELLS = ("large/yes", "medium/yes", "small/yes", "small/no")


def read(path: Path):
    return json.loads(path.read_text()) if path.is_file() else None


def seconds(run: Path) -> float:
    return sum(json.loads(r.read_text())["wall_clock_seconds"] for r in run.glob("L*/results.json"))


head = ["seed", "option", "frame", "Model_L2 L1", "Model_L2 L2", *(f"Model_L2 L2 {c}" for c in CELLS),
        "passive L1", "passive L2", "passive L3", "passive L4", "passive L2 small/yes", "L1+L2 s", "passive L4 s"]
print("| " + " | ".join(head) + " |")
print("|" + " --- |" * len(head))
for outputs in [Path(a) for a in sys.argv[1:]] or [ROOT / "outputs"]:
    for option in sorted(outputs.glob("perception/seed*/*")):
        model, passive = read(option / "L12" / "L2" / "eval.json"), read(option / "passive" / "L4" / "eval.json")
        if model is None:
            continue
        results = read(option / "L12" / "L2" / "results.json")
        frame = f"{results.get('framing', 'square')} {results['resolution']}"
        sets = model["test_sets"]
        cells = [option.parent.name[4:], option.name, frame, *(f"{100 * sets[s]['accuracy']:.1f}" for s in ("L1", "L2"))]
        breakdown = sets["L2"]["breakdown"]["by_category_label"]
        cells += [f"{100 * breakdown[c]['accuracy']:.1f}" for c in CELLS]
        if passive:
            p = passive["test_sets"]
            cells += [f"{100 * p[s]['accuracy']:.1f}" for s in ("L1", "L2", "L3", "L4")]
            cells.append(f"{100 * p['L2']['breakdown']['by_category_label']['small/yes']['accuracy']:.1f}")
        else:
            cells += ["-"] * 5
        cells += [f"{seconds(option / 'L12'):.0f}", f"{seconds(option / 'passive'):.0f}" if passive else "-"]
        print("| " + " | ".join(cells) + " |")
