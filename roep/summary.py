"""summary.json and the tables of a reproduction, from its finished runs (roep.reproduce): Tables
II-IV, the failure breakdown and, where its runs are there, Table V (roep.ablation); meta says what
every run cost and where it ran."""
from __future__ import annotations

import json
import time
from pathlib import Path

from roep import ablation, harder
from roep.choices import ACTING_DEFAULTS, NEVER_NAMED, NEVER_SURE
from roep.io import atomic_write_text
from roep.report import (
    PAPER_BASELINES,
    PAPER_STAGES,
    STAGE_SETS,
    breakdown_table,
    generalization_summary,
    generalization_table,
    read_eval,
    seeds_entry,
    seeds_table,
    single_model_table,
    summary_entry,
    write_table,
)
from roep.layout import BASELINES, HOLDOUTS, SEEDS, STAGE_ROWS, Layout


def distinct(records: list[dict], key: str) -> list:
    """The distinct values of records' `key` (dicts, or None where a record predates it), in a stable order."""
    return [json.loads(v) for v in sorted({json.dumps(r.get(key), sort_keys=True) for r in records})]


def read_wall_clock(layout: Layout) -> dict:
    """meta's share of the clock: the wall-clock seconds of every invocation that trained or evaluated."""
    invocations = json.loads(layout.clock.read_text())["invocations"] if layout.clock.is_file() else []
    return {"wall_clock_seconds": round(sum(i["seconds"] for i in invocations), 1), "invocations": invocations}


def evaluation_seconds(files) -> float:
    """The seconds of finished evaluations (an eval.partial.json is not one)."""
    return sum(json.loads(f.read_text()).get("seconds", 0.0) for f in files if not f.name.endswith(".partial.json"))


def run_seconds(directory: Path) -> dict:
    """Training episodes and wall-clock seconds of a run (all its stages) and of its evaluations, but
    for those of the ablation's and the harder world's rows (their own meta)."""
    episodes, training = 0, 0.0
    for results in sorted(directory.glob("L*/results.json")):
        r = json.loads(results.read_text())
        episodes += r["episodes"]
        training += r["wall_clock_seconds"]
    evaluation = evaluation_seconds(f for f in directory.glob("L*/eval*.json")
                                    if not (f.match(ablation.EVAL_FILES) or f.match(harder.EVAL_FILES)))
    training, evaluation = round(training, 1), round(evaluation, 1)  # the total is their sum, as printed
    return {"training_episodes": episodes, "training_seconds": training, "evaluation_seconds": evaluation,
            "seconds": round(training + evaluation, 1)}


def table_seconds(own_runs, others, eval_files: str) -> dict:
    """An optional table's cost: its own runs (training and evaluation) and its evaluations (files
    matching `eval_files`) beside the final models of the `others` run directories."""
    own = {d.name: run_seconds(d) for d in own_runs}
    of_others = evaluation_seconds(f for d in others for f in d.glob(f"L4/{eval_files}"))
    return {"runs": own, "training_seconds": round(sum(r["training_seconds"] for r in own.values()), 1),
            "evaluation_seconds": round(sum(r["evaluation_seconds"] for r in own.values()) + of_others, 1),
            "total_run_seconds": round(sum(r["seconds"] for r in own.values()) + of_others, 1)}


def ablation_seconds(layout: Layout) -> dict:
    """Table V's runs: its own curricula and its evaluations of ours."""
    return table_seconds([d for d, _ in ablation.trained_runs(layout, SEEDS)],
                         [layout.run_dir(seed=s) for s in SEEDS], ablation.EVAL_FILES)


def harder_seconds(layout: Layout) -> dict:
    """Table VI's runs: its own (L5, L6, ours_random's curriculum) and its evaluations of our final models and the baselines."""
    return table_seconds(harder.own_runs(layout), [layout.run_dir(seed=s) for s in SEEDS]
                         + [layout.run_dir(b) for b in BASELINES], harder.EVAL_FILES)


def report(layout: Layout, started: float, report_only: bool = False) -> dict:
    """The three tables and summary.json. With report_only, meta keeps the seconds of the invocation
    that reproduced the runs, not those of the report."""
    profile, out, run_dir = layout.profile, layout.results, layout.run_dir
    mains = {s: run_dir(seed=s) for s in SEEDS}
    main = mains[0]
    stage_evals = {row: {s: e for s, run in mains.items() if (e := read_eval(run / stage / "eval.json"))}
                   for row, stage in STAGE_ROWS.items()}
    stage_rows = {row: seeds_entry(found, STAGE_SETS) for row, found in stage_evals.items() if found}
    baseline_evals = {b: read_eval(run_dir(b) / "L4" / "eval.json") for b in BASELINES}
    baseline_evals["ours"] = stage_evals["Final"].get(0)  # seed 0's, from the Model_L1 the baselines start from
    baseline_evals["oracle"] = read_eval(main / "L4" / "eval_oracle.json")
    holdout_evals = {h: [e for s in SEEDS if (e := read_eval(run_dir("learned", h, s) / "L4" / "eval.json"))]
                     for h in HOLDOUTS}

    runs = {d.name: d for d in [*mains.values(), *(run_dir(b) for b in BASELINES),
                                *(run_dir("learned", h, s) for h in HOLDOUTS for s in SEEDS)]}
    per_run = {name: run_seconds(d) for name, d in runs.items()}
    records = [json.loads(f.read_text()) for d in runs.values()
               for f in [*d.glob("L*/results.json"), *d.glob("L*/eval*.json")]]
    any_eval = next((e for e in [*(f for found in stage_evals.values() for f in found.values()),
                                 *baseline_evals.values()] if e), None)
    meta = {
        "profile": profile,
        "backbone_weights": any_eval["backbone_weights"] if any_eval else None,
        "test_episodes": any_eval["test_episodes"] if any_eval else None,
        # how the learned move policies acted (acting.greedy_moves and the gates, ACTING_DEFAULTS; the
        # defaults in evaluations that predate them)
        **{key: any_eval.get(key, default) if any_eval else None for key, default in ACTING_DEFAULTS.items()},
        "runs": per_run,
        "total_training_seconds": round(sum(r["training_seconds"] for r in per_run.values()), 1),
        "total_evaluation_seconds": round(sum(r["evaluation_seconds"] for r in per_run.values()), 1),
        "total_run_seconds": round(sum(r["seconds"] for r in per_run.values()), 1),
        "this_invocation_seconds": round(time.time() - started, 1),
        # with --jobs N the runs overlap: the reproduction's own wall clock, over its invocations
        **read_wall_clock(layout),
        # where the runs trained and were evaluated (device=, roep.devices), and with which packages
        "devices": sorted({r.get("device_name", "not recorded") for r in records}),
        "versions": distinct(records, "versions"),
        "cpu_kernels": distinct(records, "cpu_kernels"),
    }
    entries = ablation.summary(layout, SEEDS, STAGE_SETS)
    if entries:  # Table V's cost, apart from the paper's tables' (--ablation)
        meta["ablation"] = ablation_seconds(layout)
    harder_entries = harder.summary(layout)
    if harder_entries:  # Table VI's (--harder)
        meta["harder"] = harder_seconds(layout)
    earlier = out / "summary.json"
    if report_only and earlier.is_file():
        kept = json.loads(earlier.read_text()).get("meta", {}).get("this_invocation_seconds")
        if kept is not None:
            meta["this_invocation_seconds"] = kept
    made_by = f"profile `{profile}`; backbone weights `{meta['backbone_weights']}`"
    header = [f"{made_by}; learned move policies act by `{meta['greedy_moves']}` (acting.greedy_moves)"
              + ("" if meta["stop_when_sure"] in (None, NEVER_SURE) else
                 f" and stop where the predictor is surer than {meta['stop_when_sure']} (acting.stop_when_sure)"
                 + ("" if not meta["stop_when_sure_from"] else
                    f" after {meta['stop_when_sure_from']} move(s) or more (acting.stop_when_sure_from)"))
              + ("" if meta["stop_when_named"] in (None, NEVER_NAMED) else
                 f", and where more than {meta['stop_when_named']} other objects are named and the predictor answers "
                 "no (acting.stop_when_named)"),
              f"test episodes per test set: {meta['test_episodes']} (fixed test seeds, the same for every model)",
              "accuracy in %, 95% CI is the Wilson interval; moves: mean moves per episode; "
              "paper: the published figure"]
    main_runs = [per_run[run.name] for run in mains.values()]
    write_table(seeds_table(stage_rows, PAPER_STAGES, STAGE_SETS), out, "table_stages",
                "Table III: the curriculum's stage models on every test set, over seeds",
                header[:2] + [f"mean and sd over the seeds' models (seed={','.join(map(str, SEEDS))}); moves: mean "
                              "moves per episode; table agreement, moves where none needed, best side share: "
                              "the reasoning metrics (docs/evaluation.md), means; paper: the published figure",
                              f"our curriculum, per seed: {main_runs[0]['training_episodes']} training episodes, "
                              f"{sum(r['seconds'] for r in main_runs) / len(main_runs) / 60:.1f} min on average "
                              "(training + evaluation)"])
    baseline_runs = ", ".join(f"{b} {per_run[run_dir(b).name]['training_episodes']} episodes"
                              for b in BASELINES)
    write_table(single_model_table(baseline_evals, PAPER_BASELINES, STAGE_SETS, "model"), out, "table_baselines",
                "Table II: baselines against our final model",
                header + [f"baselines: the same network, trained on L4 from our seed 0 Model_L1 ({baseline_runs}); "
                          "ours: that seed's final model (Table III gives the mean over seeds); "
                          "oracle: its predictor with ground-truth moves (not in the paper)"])
    baseline_rows = {row: summary_entry(e, STAGE_SETS) for row, e in baseline_evals.items() if e}
    write_table(breakdown_table({**stage_rows, **{b: c for b, c in baseline_rows.items() if b != "ours"}}, STAGE_SETS),
                out, "table_breakdown", "Where the models fail: accuracy % by the query's category x label, and "
                "for present queries by the most pixels of it seen in one view",
                header[:2] + ["stage models: the mean over seeds; cells with no episode are empty; eval.json gives "
                              "each cell's episodes"])
    write_table(generalization_table(holdout_evals), out, "table_generalization",
                "Table IV: generalisation to held-out object pairs",
                header + ["mean and sd over the seeds' models (each seed has its own holdout draw)"])
    summary = {
        "stages": stage_rows,
        "baselines": baseline_rows,
        "generalization": {h: generalization_summary(e) for h, e in holdout_evals.items() if e},
        **({"ablation": entries} if entries else {}),
        **({"harder": harder_entries} if harder_entries else {}),
        "meta": meta,
    }
    if entries:
        cost = meta["ablation"]
        ablation.write_table(layout, entries, STAGE_SETS, [
            made_by, header[1],
            f"mean and sd over the seeds' final models (seed={','.join(map(str, SEEDS))}); each row acts as it says, "
            "not as the profile; paper: the published Final beside paper_rule",
            f"the ablation's own curricula: {cost['training_seconds'] / 3600:.2f} h of training; its runs in all "
            f"(training and evaluation): {cost['total_run_seconds'] / 3600:.2f} h (summary.json, meta.ablation)"])
    if harder_entries:
        cost = meta["harder"]
        harder.write_table(layout, harder_entries, [
            made_by, header[1],
            f"learned rows: mean and sd over the seeds' models (seed={','.join(map(str, SEEDS))}), acting as the "
            "profile; passive, exhaustive, oracle: seed 0; L4-random, L5-random: L4's and L5's episodes in random looks",
            f"its own runs (L5 and L6; ours_random's L1-L4 too): {cost['training_seconds'] / 3600:.2f} h of training; its runs in all "
            f"(training and evaluation): {cost['total_run_seconds'] / 3600:.2f} h (summary.json, meta.harder)"])
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    return summary


