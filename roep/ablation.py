"""Table V: what each of the profile's departures from the paper buys (./reproduce.sh --ablation).

From `paper_rule` (our perception, the paper's learning rule made to explore, the paper's acting)
each row adds one departure, to `ours` (the profile as it is); `count_stop` adds the opt-in
two-object stop (acting=two_objects), and `no_count` is ours with a head that does not count the
named objects. A row either trains curricula of its own (seeds 0-2, python train.py with its
overrides; their eval.json) or acts our curriculum's final models otherwise (eval_ablation_<row>.json
beside them); every row plays the same test episodes.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from roep.choices import profile_acting

EVAL_FILES = "eval_ablation_*.json"  # the acting rows' evaluations of our final models (their tags)


@dataclass(frozen=True)
class Row:
    name: str
    adds: str  # what it adds to the row above it
    training: tuple[str, ...] | None  # train.py overrides of its own curricula; None: our curriculum's models
    acting: dict  # how its learned move policies act (ACTING_DEFAULTS' keys)
    tag: str | None = None  # its evaluation's file, eval_<tag>.json; None: the model's own eval.json


def rows(profile: str) -> list[Row]:
    """The table's rows, in order; the acting rows take their values from conf/acting/ (paper, the
    profile's, two_objects)."""
    paper, ours, two = profile_acting(profile, "paper"), profile_acting(profile), profile_acting(profile, "two_objects")

    def ours_in(*keys: str) -> dict:
        return {**paper, **{key: ours[key] for key in keys}}

    return [
        Row("paper_rule", "our perception; the paper's REINFORCE + cross-entropy, made to explore (learner=explore); "
            "the paper's acting (acting=paper)", ("learner=explore", "acting=paper"), paper),
        Row("teacher", "+ our learner (learner=ours): the oracle teacher and imitation, the move policy's own rate",
            None, paper, "ablation_teacher"),
        Row("move_or_stop", "+ deciding to move before where (acting.greedy_moves=move_or_stop)", None,
            ours_in("greedy_moves"), "ablation_move_or_stop"),
        Row("ours", "+ stopping after a look once the predictor is sure (acting.stop_when_sure): the profile", None, ours),
        Row("count_stop", "+ stopping where two other objects are named and the answer is no (acting=two_objects, "
            "opt-in: true only in a world of two objects at most)", None, two, "ablation_count_stop"),
        Row("no_count", "ours with a head that does not count the objects named (perception.fusion=detect_inventory)",
            ("perception.fusion=detect_inventory",), ours),
    ]


def run_dir(layout, row: Row, seed: int) -> Path:
    """Where the row's curriculum of `seed` trains: its own (ablation_<row>-seed<S>), or ours."""
    if row.training is None:
        return layout.run_dir(seed=seed)
    return layout.outputs / layout.profile / f"ablation_{row.name}-seed{seed}"


def trained_runs(layout, seeds) -> list[tuple[Path, list[str]]]:
    """(run directory, train.py overrides) of each curriculum the table trains itself."""
    return [(run_dir(layout, row, s), [f"seed={s}", f"experiment={run_dir(layout, row, s).name}", *row.training])
            for row in rows(layout.profile) if row.training is not None for s in seeds]


def evaluations(layout, seeds, sets) -> list:
    """The EvalJobs of every row's final models, each acting as its row does, but for a row that is our
    curriculum's own evaluation (`ours`: no curricula and no tag of its own), which the reproduction
    makes in any case."""
    from roep.evaluation import EvalJob

    return [EvalJob(run_dir(layout, row, s) / "L4" / "final.pt", list(sets), acting=row.acting, tag=row.tag)
            for row in rows(layout.profile) if row.training is not None or row.tag is not None for s in seeds]


def summary(layout, seeds, sets) -> dict:
    """summary.json's `ablation`: row -> test set -> accuracy, moves, their sd, each seed's figures and
    the reasoning metrics (seeds_entry), over the seeds whose evaluation is there."""
    from roep.evaluation import eval_path
    from roep.report import read_eval, seeds_entry

    out = {}
    for row in rows(layout.profile):
        found = {s: e for s in seeds
                 if (e := read_eval(eval_path(run_dir(layout, row, s) / "L4" / "final.pt", None, tag=row.tag)))}
        if found:
            out[row.name] = seeds_entry(found, sets)
    return out


def write_table(layout, entries: dict, sets, header: list[str]) -> None:
    """table_ablation.{md,csv,tex}: Table III's columns for each row, the paper's Final beside paper_rule."""
    from roep.report import PAPER_STAGES, seeds_table, write_table as write

    adds = [f"`{row.name}`: {row.adds}" for row in rows(layout.profile)]
    write(seeds_table(entries, {"paper_rule": PAPER_STAGES["Final"]}, sets), layout.results, "table_ablation",
          "Table V: what each departure from the paper buys, one at a time (final models)", header + adds)
