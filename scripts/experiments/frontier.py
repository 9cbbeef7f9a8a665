"""Accuracy against moves of the final models, mean over seeds: the gate's values and the options of
side_by_side.sh on one picture, each set its own panel.

    python scripts/experiments/frontier.py OUT.png CONTROL [OPTION ...]
    e.g. frontier.py docs/frontier.png quick everystep keepactor longL4

Each option's figures: its own eval.json (its profile's stop_when_sure) and every copy sure_stop.py
made of its final models on the same 2000 test episodes (outputs/sure_stop/e2000/irrl_seed<S>_<NAME>-c<C>),
a curve where there are several values of C, else a point; CONTROL's is drawn in black. Only seeds
every point has are averaged; ROEP_SIDE_OUT=DIR reads the options from DIR (default outputs/irrl).
"""
import json
import os
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

SETS = ("L2", "L3", "L4")


def read(eval_json: Path, option: str, seed: int) -> list[dict]:
    """One eval.json's rows; its gate is the stop_when_sure it records (sure_stop.py's copies record theirs)."""
    report = json.loads(eval_json.read_text())
    t, gate = report["test_sets"], report["stop_when_sure"]
    return [{"option": option, "seed": seed, "gate": gate, "set": s, "episodes": t[s]["episodes"],
             "accuracy": 100 * t[s]["accuracy"], "moves": t[s]["moves"]} for s in SETS if s in t]


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        print(__doc__, file=sys.stderr)
        return 2
    png, control, options = Path(argv[0]), argv[1], argv[2:]
    root = Path(os.environ.get("ROEP_SIDE_OUT", "outputs/irrl"))
    rows = []
    for option in [control, *options]:
        for run in sorted(root.glob(f"seed*/{option}/L4/eval.json")):
            seed = int(run.parts[-4][4:])
            rows += read(run, option, seed)
            for copy in sorted(Path("outputs/sure_stop/e2000").glob(f"{root.name}_seed{seed}_{option}-c*/eval.json")):
                rows += read(copy, option, seed)
    table = pd.DataFrame(rows)
    if table.empty:
        print(f"error: no eval.json of {control} under {root}", file=sys.stderr)
        return 2
    if (table["episodes"] != 2000).any():
        print("error: every point must be played on the 2000 test episodes", file=sys.stderr)
        return 2
    points = table.groupby(["option", "gate", "set"])
    seeds = set.intersection(*(set(s) for s in points["seed"].apply(set)))
    mean = table[table["seed"].isin(seeds)].groupby(["option", "gate", "set"], sort=False)[
        ["accuracy", "moves"]].mean().reset_index()
    fig, axes = plt.subplots(1, len(SETS), figsize=(4.2 * len(SETS), 3.6))
    for ax, s in zip(axes, SETS):
        here = mean[mean["set"] == s]
        for option in [control, *options]:
            curve = here[here["option"] == option].sort_values("gate")
            if curve.empty:
                continue
            style = dict(color="k") if option == control else {}
            label = f"{option}, stop_when_sure C" if len(curve) > 1 else f"{option} (C {curve['gate'].iloc[0]:g})"
            ax.plot(curve["moves"], curve["accuracy"], "o-" if len(curve) > 1 else "s", label=label, **style)
            if len(curve) > 1:
                for _, r in curve.iterrows():
                    ax.annotate(f"{r['gate']:g}", (r["moves"], r["accuracy"]), textcoords="offset points",
                                xytext=(4, -10), fontsize=7)
        ax.set(title=f"{s}, mean of seeds {','.join(map(str, sorted(seeds)))}", xlabel="moves per episode",
               ylabel="accuracy %")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    tmp = png.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=120)
    tmp.replace(png)
    print(mean.sort_values(["set", "option", "gate"]).to_string(index=False, float_format="%.2f",
                                                             formatters={"gate": "{:g}".format}))
    print(f"wrote {png}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
