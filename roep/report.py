"""The paper's three tables, the summary and the figures, built from finished runs' eval.json files.

Tables come as Markdown (with a header saying how they were made), CSV and LaTeX; every row puts
the paper's number beside ours. A run that did not finish has no eval.json and so no row: the
caller (roep.reproduce) names what is missing.
"""
from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from roep.io import atomic_write_text
from roep.scenes import LEVEL_NAMES
from roep.show import animate, pyplot, save_figure

# Paper figures (REFERENCE.md section 8; Tables II-IV of the paper): accuracy in %, moves.
PAPER_STAGES = {
    "Model_L1": {"L1": (99.4, 0.0), "L2": (68.3, 0.0), "L3": (74.4, 0.0), "L4": (80.8, 0.0)},
    "Model_L2": {"L1": (90.9, 0.02), "L2": (97.4, 0.01), "L3": (77.7, 0.07), "L4": (88.5, 0.03)},
    "Model_L3": {"L1": (88.7, 1.20), "L2": (91.2, 0.64), "L3": (98.3, 1.23), "L4": (92.6, 1.00)},
    "Final": {"L1": (99.0, 0.74), "L2": (97.1, 0.39), "L3": (96.9, 1.02), "L4": (97.2, 0.71)},
}
_BASELINE_MOVES = {"passive": 0.0, "random": 1.82, "exhaustive": 6.0}  # the paper gives one figure each
_BASELINE_ACCURACY = {
    "passive": {"L1": 98.0, "L2": 96.1, "L3": 77.6, "L4": 90.3},
    "random": {"L1": 97.6, "L2": 92.6, "L3": 83.3, "L4": 91.1},
    "exhaustive": {"L1": 99.2, "L2": 96.4, "L3": 97.4, "L4": 97.4},
}
PAPER_BASELINES = {
    **{row: {k: (acc, _BASELINE_MOVES[row]) for k, acc in accs.items()} for row, accs in _BASELINE_ACCURACY.items()},
    "ours": PAPER_STAGES["Final"],
    "oracle": {},  # ours, not in the paper
}
PAPER_GENERALIZATION = {
    "21": {"L1": (98.6, 0.651), "L2-training": (96.8, 0.262), "L3-training": (94.7, 0.873),
           "L2-holdout": (95.8, 0.399), "L3-holdout": (91.5, 0.895)},
    "42": {"L1": (98.8, 0.629), "L2-training": (97.2, 0.197), "L3-training": (96.2, 0.892),
           "L2-holdout": (92.7, 0.317), "L3-holdout": (86.7, 0.841)},
}
STAGE_SETS = ("L1", "L2", "L3", "L4")
GENERALIZATION_SETS = ("L1", "L2-training", "L3-training", "L2-holdout", "L3-holdout")


def test_set_title(name: str) -> str:
    level, _, pairs = name.partition("-")
    return LEVEL_NAMES[level] + (f" ({pairs})" if pairs else "")


def read_eval(path: Path) -> dict | None:
    return json.loads(path.read_text()) if path.is_file() else None


def _paper(paper: dict, row: str, test_set: str) -> tuple[float, float] | tuple[None, None]:
    return paper.get(row, {}).get(test_set, (None, None))


def single_model_table(evals: dict[str, dict | None], paper: dict, sets, row_title: str) -> pd.DataFrame:
    """One row per (model, test set): accuracy with its 95% interval and moves, beside the paper's."""
    rows = []
    for row, report in evals.items():
        if report is None:
            continue
        for name in sets:
            r = report["test_sets"].get(name)
            if r is None:
                continue
            paper_acc, paper_moves = _paper(paper, row, name)
            lo, hi = r["accuracy_ci95"]
            rows.append({row_title: row, "test set": test_set_title(name), "accuracy %": 100 * r["accuracy"],
                         "95% CI": f"{100 * lo:.1f}-{100 * hi:.1f}", "moves": r["moves"],
                         "paper accuracy %": paper_acc, "paper moves": paper_moves, "episodes": r["episodes"]})
    return pd.DataFrame(rows)


REASONING_KEYS = ("table_agreement", "moves_no_move_needed", "best_side_share")


def _mean(values) -> float | None:
    found = [v for v in values if v is not None]
    return sum(found) / len(found) if found else None


def _sd(values) -> float | None:
    found = [v for v in values if v is not None]
    return float(pd.Series(found).std(ddof=1)) if len(found) > 1 else None


def mean_breakdown(breakdowns: list[dict]) -> dict:
    """The cell-by-cell mean of several models' breakdowns of one test set (the same episodes, so
    the same cells; a pixel bin's episodes can differ with the moves, so each cell's are summed)."""
    def merge(cells: list[dict]) -> dict:
        return {"accuracy": _mean(c["accuracy"] for c in cells), "episodes": sum(c["episodes"] for c in cells)}

    first = breakdowns[0]
    out = {"by_category_label": {k: merge([b["by_category_label"][k] for b in breakdowns])
                                 for k in first["by_category_label"]}}
    for key in ("by_seen_pixels", "small_by_seen_pixels"):  # the latter: not in evaluations that predate it
        pixels = [b.get(key) for b in breakdowns]
        out[key] = None if any(p is None for p in pixels) else {k: merge([p[k] for p in pixels]) for k in pixels[0]}
    return out


def seeds_entry(reports: dict[int, dict], sets) -> dict:
    """A stage model's row of summary.json over its seeds' models (seed -> eval.json): per test set
    the mean accuracy and moves, their sd, each seed's figures, the reasoning metrics and the
    breakdown as means over the seeds."""
    out = {}
    for name in sets:
        found = {seed: r["test_sets"][name] for seed, r in reports.items() if name in r["test_sets"]}
        if not found:
            continue
        cells = list(found.values())
        out[name] = {"accuracy": _mean(c["accuracy"] for c in cells), "moves": _mean(c["moves"] for c in cells),
                     "accuracy_sd": _sd([c["accuracy"] for c in cells]), "moves_sd": _sd([c["moves"] for c in cells]),
                     "seeds": {str(s): {"accuracy": c["accuracy"], "moves": c["moves"]} for s, c in found.items()},
                     **{k: _mean(c.get(k) for c in cells) for k in REASONING_KEYS}}
        if all("breakdown" in c for c in cells):
            out[name]["breakdown"] = mean_breakdown([c["breakdown"] for c in cells])
    return out


def seeds_table(rows: dict[str, dict], paper: dict, sets) -> pd.DataFrame:
    """Table III over seeds: per (model, test set) the mean and sd over the seeds' models, with the
    reasoning metrics (means), beside the paper's figures; rows from seeds_entry."""
    table = []
    for row, cells in rows.items():
        for name in sets:
            c = cells.get(name)
            if c is None:
                continue
            paper_acc, paper_moves = _paper(paper, row, name)
            pct = lambda v: None if v is None else 100 * v
            table.append({"model": row, "test set": test_set_title(name), "seeds": len(c["seeds"]),
                          "accuracy %": pct(c["accuracy"]), "accuracy sd": pct(c["accuracy_sd"]),
                          "moves": c["moves"], "moves sd": c["moves_sd"],
                          "table agreement": c["table_agreement"], "moves where none needed": c["moves_no_move_needed"],
                          "best side share": c["best_side_share"],
                          "paper accuracy %": paper_acc, "paper moves": paper_moves})
    return pd.DataFrame(table)


def breakdown_table(rows_of_cells: dict[str, dict], sets) -> pd.DataFrame:
    """Where each model fails: one row per (model, test set), accuracy % by the query's category x
    label and, for present queries, by the most pixels of it seen in one view (summary.json's rows,
    whose `breakdown` is eval.json's, or the mean over seeds)."""
    rows = []
    for row, cells_of_sets in rows_of_cells.items():
        for name in sets:
            found = cells_of_sets.get(name, {}).get("breakdown")
            if found is None:
                continue
            cells = {**found["by_category_label"],
                     **{f"seen {k} px": v for k, v in (found["by_seen_pixels"] or {}).items()},
                     **{f"small/yes, seen {k} px": v for k, v in (found.get("small_by_seen_pixels") or {}).items()}}
            rows.append({"model": row, "test set": test_set_title(name),
                         **{k: None if c["accuracy"] is None else 100 * c["accuracy"] for k, c in cells.items()}})
    return pd.DataFrame(rows)


def generalization_table(evals: dict[str, list[dict]]) -> pd.DataFrame:
    """Per holdout size and test set: mean and spread (sd) over the seeds' models."""
    rows = []
    for size, reports in evals.items():
        for name in GENERALIZATION_SETS:
            found = [r["test_sets"][name] for r in reports if name in r["test_sets"]]
            if not found:
                continue
            acc = pd.Series([100 * f["accuracy"] for f in found])
            moves = pd.Series([f["moves"] for f in found])
            paper_acc, paper_moves = _paper(PAPER_GENERALIZATION, size, name)
            rows.append({"holdout": size, "test set": test_set_title(name), "seeds": len(found),
                         "accuracy %": acc.mean(), "accuracy sd": acc.std(ddof=1) if len(found) > 1 else None,
                         "moves": moves.mean(), "moves sd": moves.std(ddof=1) if len(found) > 1 else None,
                         "paper accuracy %": paper_acc, "paper moves": paper_moves,
                         "episodes": found[0]["episodes"]})
    return pd.DataFrame(rows)


def write_table(table: pd.DataFrame, out_dir: Path, name: str, title: str, header: list[str]) -> None:
    """name.md (title, how it was made, the table), name.csv and name.tex, each written atomically."""
    formatted = table.copy()
    for column in formatted.columns:
        if formatted[column].dtype.kind == "f":
            digits = 3 if any(word in column for word in ("moves", "agreement", "share")) else 1
            formatted[column] = formatted[column].map(lambda v, d=digits: "" if pd.isna(v) else f"{v:.{d}f}")
    markdown = f"# {title}\n\n" + "".join(f"- {line}\n" for line in header) + "\n"
    markdown += formatted.to_markdown(index=False) + "\n"
    atomic_write_text(out_dir / f"{name}.md", markdown)
    atomic_write_text(out_dir / f"{name}.csv", table.to_csv(index=False))
    latex = formatted.to_latex(index=False, caption=title, label=f"table:{name}").replace("%", r"\%")
    atomic_write_text(out_dir / f"{name}.tex", latex)


def summary_entry(report: dict, sets) -> dict:
    """A model's row of summary.json: per test set its accuracy, moves, reasoning metrics and failure
    breakdown."""
    return {name: {key: report["test_sets"][name][key] for key in ("accuracy", "moves", *REASONING_KEYS, "breakdown")
                   if key in report["test_sets"][name]}
            for name in sets if name in report["test_sets"]}


def generalization_summary(reports: list[dict]) -> dict:
    out = {}
    for name in GENERALIZATION_SETS:
        found = [r["test_sets"][name] for r in reports if name in r["test_sets"]]
        if found:
            out[name] = {"accuracy": sum(f["accuracy"] for f in found) / len(found),
                         "moves": sum(f["moves"] for f in found) / len(found), "seeds": len(found)}
    return out


# ---- figures ------------------------------------------------------------------------------------
def read_scalar(stage_dir: Path, key: str) -> pd.DataFrame:
    path = stage_dir / "logs" / "scalars" / f"{key}.csv"
    if not path.is_file():
        return pd.DataFrame(columns=["episodes", key])
    return pd.read_csv(path, header=None, names=["episodes", key])


def training_curves(runs: dict[str, Path], out: Path, stages=STAGE_SETS) -> Path:
    """Accuracy and mean moves against training episodes (the paper's Fig. 3): one colour per stage,
    one line style per run (label -> run folder, e.g. each seed's curriculum). A stage acted wholly by
    the teacher logs none of its policy's episodes: it keeps its place on the axis, shaded."""
    plt = pyplot()
    fig, (acc_ax, moves_ax, agree_ax) = plt.subplots(1, 3, figsize=(15, 3.8))
    colours = {stage: f"C{k}" for k, stage in enumerate(stages)}
    for (label, run_dir), style in zip(runs.items(), ("-", "--", ":", "-.")):
        offset = 0
        for stage in stages:
            acc, moves = read_scalar(run_dir / stage, "accuracy"), read_scalar(run_dir / stage, "moves")
            agree = read_scalar(run_dir / stage, "table_agreement")
            if acc.empty:
                results = run_dir / stage / "results.json"
                taught = json.loads(results.read_text())["taught_episodes"] if results.is_file() else 0
                if taught and style == "-":
                    for ax in (acc_ax, moves_ax, agree_ax):
                        ax.axvspan(offset, offset + taught, color="0.93", lw=0)
                    moves_ax.text(offset + taught / 2, 0.5, f"{stage}\nby the\noracle", ha="center",
                                  va="center", fontsize=7, color="0.4", transform=moves_ax.get_xaxis_transform())
                offset += taught
                continue
            if not agree.empty:
                agree_ax.plot(offset + agree["episodes"], agree["table_agreement"], style, color=colours[stage])
            name = f"{stage} ({LEVEL_NAMES[stage]})" + (f", {label}" if len(runs) > 1 else "")
            acc_ax.plot(offset + acc["episodes"], 100 * acc["accuracy"], style, color=colours[stage], label=name)
            moves_ax.plot(offset + moves["episodes"], moves["moves"], style, color=colours[stage])
            offset += int(acc["episodes"].max())
            if style == "-":
                for ax in (acc_ax, moves_ax, agree_ax):
                    ax.axvline(offset, color="0.85", lw=0.8)
    low = min([40.0] + [min(line.get_ydata()) - 5 for line in acc_ax.get_lines()])
    acc_ax.set(xlabel="training episodes (curriculum)", ylabel="training accuracy %", ylim=(max(low, 0), 100))
    moves_ax.set(xlabel="training episodes (curriculum)", ylabel="mean moves per episode")
    agree_ax.set(xlabel="training episodes (curriculum)", ylabel="first action agrees with the table", ylim=(0, 1.02))
    acc_ax.legend(fontsize=7 if len(runs) > 1 else 8, ncol=2 if len(runs) > 1 else 1)
    acc_ax.grid(alpha=0.3)
    moves_ax.grid(alpha=0.3)
    agree_ax.grid(alpha=0.3)
    names = ", ".join(runs) if len(runs) > 1 else next(iter(runs.values())).name
    fig.suptitle(f"Training curves ({names}): sampled moves, averaged per logging window")
    return save_figure(fig, out, dpi=100)


def _outcome_text(episode, i: int) -> str:
    from roep.env import ANSWERS

    answer, label = ANSWERS[int(episode["answer"][i])], ANSWERS[int(episode["label"][i])]
    return f"answer {answer} ({'right' if answer == label else 'wrong'}: {label})"


def _frames(episodes, i: int) -> list[tuple]:
    """(pixels HxWx3, caption) of each step episode i saw."""
    from roep.env import MOVES

    out = []
    for t in range(int(episodes["steps", "mask"][i].sum())):
        move = MOVES[int(episodes["steps", "move"][i, t])]
        caption = f"t={t} view {int(episodes['steps', 'view'][i, t])}\n"
        caption += move if move != "stop" else _outcome_text(episodes, i)
        out.append((episodes["steps", "pixels"][i, t].permute(1, 2, 0).numpy(), caption))
    return out


def pick_episodes(episodes, count: int = 4) -> list[int]:
    """A few telling episodes: mostly ones that moved (occlusion reasoning), one that did not;
    still ones fill the rest when the model seldom moves."""
    moved = [i for i in range(len(episodes)) if int(episodes["moves"][i]) > 0]
    still = [i for i in range(len(episodes)) if int(episodes["moves"][i]) == 0]
    return (moved[: count - 1] + still[:1] + moved[count - 1:] + still[1:])[:count]


def episode_strips(episodes, chosen: list[int], out: Path) -> Path:
    """Egocentric frame strips of some test episodes with query, moves and answer (the paper's Fig. 4)."""
    from roep.objects import NAMES

    plt = pyplot()
    strips = [_frames(episodes, i) for i in chosen]
    width = max(4, *(len(s) for s in strips))
    fig, axes = plt.subplots(len(strips), width, figsize=(2.2 * width, 2.7 * len(strips)), squeeze=False)
    for row, (i, strip) in zip(axes, zip(chosen, strips)):
        objects = " + ".join(NAMES[int(k)] for k in episodes["objects"][i] if k >= 0)
        for t, ax in enumerate(row):
            ax.set_axis_off()
            if t < len(strip):
                ax.imshow(strip[t][0])
                query = f'"{NAMES[int(episodes["query"][i])]}?" on: {objects}\n' if t == 0 else "\n"
                ax.set_title(query + strip[t][1], fontsize=7, loc="left")
    fig.suptitle("Test episodes of the final model (L4-overall): what the robot saw at each step")
    return save_figure(fig, out, dpi=100, top=1 - 0.35 / fig.get_figheight())


def episode_gif(episodes, i: int, out: Path, seconds_per_frame: float = 0.9) -> Path:
    """One episode as a short animated GIF, the query and the step written on each frame."""
    from roep.objects import NAMES

    frames = _frames(episodes, i)
    query = f'"{NAMES[int(episodes["query"][i])]}?"'
    panels = [(pixels, f"{query}  " + caption.replace("\n", "  "))
              for pixels, caption in [(frames[0][0], "the question"), *frames]]  # the question first
    return animate(panels, out, seconds_per_frame)


def glance(summary: dict) -> str:
    """The three tables of a summary.json at a glance, as Markdown: one row per model, one column per
    test set, each cell `ours accuracy % / moves (paper's)`."""

    def cell(ours: dict | None, paper: tuple) -> str:
        if not ours:
            return "-"
        sd = ours.get("accuracy_sd")
        text = f"{100 * ours['accuracy']:.1f}" + (f" ± {100 * sd:.1f}" if sd is not None else "") + f" / {ours['moves']:.2f}"
        return text + (f" ({paper[0]:g} / {paper[1]:g})" if paper[0] is not None else "")

    def block(title: str, rows: dict, paper: dict, sets) -> list[str]:
        head = [f"**{title}**", "", "| model | " + " | ".join(test_set_title(s) for s in sets) + " |",
                "|---" * (len(sets) + 1) + "|"]
        return head + [f"| {row} | " + " | ".join(cell(cells.get(s), _paper(paper, row, s)) for s in sets) + " |"
                       for row, cells in rows.items()] + [""]

    general = {f"holdout {h}": cells for h, cells in summary.get("generalization", {}).items()}
    paper_general = {f"holdout {h}": cells for h, cells in PAPER_GENERALIZATION.items()}
    lines = block("Table III, the curriculum's stage models", summary.get("stages", {}), PAPER_STAGES, STAGE_SETS)
    lines += block("Table II, baselines", summary.get("baselines", {}), PAPER_BASELINES, STAGE_SETS)
    lines += block("Table IV, held-out pairs (mean over seeds)", general, paper_general, GENERALIZATION_SETS)
    return "\n".join(lines)


def main(argv=None) -> int:
    import argparse
    import sys

    parser = argparse.ArgumentParser(description="python -m roep.report results/quick: the tables at a glance")
    parser.add_argument("results", type=Path, help="a results/<profile> folder with a summary.json")
    args = parser.parse_args(argv)
    summary = args.results / "summary.json"
    if not summary.is_file():
        print(f"error: {summary} does not exist; ./reproduce.sh writes it", file=sys.stderr)
        return 2
    print(glance(json.loads(summary.read_text())))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
