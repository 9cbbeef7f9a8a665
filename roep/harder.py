"""Table VI: the harder world, three and four objects and randomised looks (./reproduce.sh --harder).

Rows: `zero_shot`, our final models untouched; `ours`, those models trained on further, L5 then L6
(runs harder_ours-seed<S>); `ours_random`, our curriculum L1 -> L6 wholly in randomised looks
(env.appearance=random, harder_ours_random-seed<S>), on a backbone pretrained in random looks
(profile.backbone_random_looks: the fixed-look backbone's frozen features do not carry over); the trained `passive` and `exhaustive` baselines; the `oracle`
(perfect perception's looks, our seed 0 predictor). Columns: L4, L5, L6 and the random-looking L4
and L5 (the very episodes of L4 and L5). Every learned row acts by the profile's acting; every
model plays the same test episodes.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from roep.layout import BASELINES, SEEDS

SETS = ("L4", "L5", "L6", "L4-random", "L5-random")
EVAL_FILES = "eval_harder_*.json"  # its evaluations beside the models of other tables (tag)
STAGES = ("L5", "L6")  # trained on after our L4, in this order


@dataclass(frozen=True)
class Row:
    name: str
    what: str
    training: tuple[str, ...] | None = None  # train.py overrides of its own L5 and L6 runs; None: none
    policy: str | None = None  # the move rule it plays by (None: the model's own)
    random_looks: bool = False  # its own curriculum L1 -> L4 first, all in random looks, on their backbone


ROWS = (
    Row("zero_shot", "our final models (L1-L4), untouched"),
    Row("ours", "our final models trained on: L5, then L6", ()),
    Row("ours_random", "our curriculum L1 -> L6 in randomised looks (env.appearance=random), on a backbone pretrained "
        "in them (profile.backbone_random_looks)", (), random_looks=True),
    Row("passive", "the passive baseline (its own L4 training): answers from the start view", policy="passive"),
    Row("exhaustive", "the exhaustive baseline (its own L4 training): six moves", policy="exhaustive"),
    Row("oracle", "ground-truth looks (the reasoning table for N objects), our seed 0 predictor", policy="oracle"),
)


def run_dir(layout, row: Row, seed: int) -> Path:
    return layout.outputs / layout.profile / f"harder_{row.name}-seed{seed}"


def model(layout, row: Row, seed: int) -> Path:
    """The final model a row plays with at `seed`."""
    if row.training is not None:
        return run_dir(layout, row, seed) / STAGES[-1] / "final.pt"
    if row.policy in BASELINES:  # the trained baseline of that move rule
        return layout.run_dir(row.name) / "L4" / "final.pt"
    return layout.run_dir(seed=seed) / "L4" / "final.pt"


def seeds_of(row: Row) -> tuple[int, ...]:
    """The baselines and the oracle have one seed (Table II's), the learned rows three."""
    return SEEDS if row.policy is None else SEEDS[:1]


def tag(row: Row) -> str | None:
    """Its evaluation's file beside the model (eval_<tag>.json); None: a trained row's own eval.json."""
    return None if row.training is not None else f"harder_{row.name}"


def random_looks_backbone(profile: str) -> list[str]:
    """The train.py overrides of a run in random looks: the looks, and the profile's backbone for them."""
    from omegaconf import OmegaConf

    from roep.choices import CONF

    backbone = OmegaConf.load(CONF / "profile" / f"{profile}.yaml").get("backbone_random_looks")
    return ["env.appearance=random", *([f"profile.backbone={backbone}"] if backbone else [])]


def trained_runs(layout) -> list[tuple[Path, str, list[str], str | None]]:
    """(run directory, stage, train.py overrides, the stage it waits for) of each run the table trains,
    in order. `ours`: L5 starts from our final model of its seed, L6 from its L5. `ours_random`: its own
    curriculum (stage "L4": the run that trains L1 -> L4), then L5 and L6 from it."""
    out = []
    for row in ROWS:
        if row.training is None:
            continue
        own = [*row.training, *(random_looks_backbone(layout.profile) if row.random_looks else [])]
        for s in SEEDS:
            d = run_dir(layout, row, s)
            common = [f"seed={s}", f"run_dir={d}", f"experiment={d.name}"]  # experiment: its logs' name
            before = None
            start = [f"init_from={layout.run_dir(seed=s) / 'L4' / 'final.pt'}"]
            if row.random_looks:
                out.append((d, "L4", [*common, *own], None))
                before, start = "L4", []
            for stage in STAGES:
                out.append((d, stage, [*common, f"+stage={stage}", *start, *own], before))
                before, start = stage, []  # the next stage starts from this run's own (train.py's +stage)
    return out


def own_runs(layout) -> list[Path]:
    """The run directories the table trains (each with its L5 and L6)."""
    return list(dict.fromkeys(d for d, *_ in trained_runs(layout)))


def evaluations(layout) -> list:
    """The EvalJobs of every row on the table's test sets."""
    from roep.evaluation import EvalJob

    return [EvalJob(model(layout, row, s), list(SETS), policy=row.policy, acting=layout.acting if row.policy is None
                    else None, tag=tag(row)) for row in ROWS for s in seeds_of(row)]


def summary(layout) -> dict:
    """summary.json's `harder`: row -> test set -> accuracy, moves, their sd and each seed's figures
    (roep.report.seeds_entry), over the seeds whose evaluation is there."""
    from roep.evaluation import eval_path
    from roep.report import read_eval, seeds_entry

    out = {}
    for row in ROWS:
        found = {s: e for s in seeds_of(row) if (e := read_eval(eval_path(model(layout, row, s), None, tag=tag(row))))}
        if found:
            out[row.name] = seeds_entry(found, SETS)
    return out


def write_table(layout, entries: dict, header: list[str]) -> None:
    """table_harder.{md,csv,tex}: each row's accuracy and moves on the five sets."""
    from roep.report import seeds_table, write_table as write

    notes = [f"`{row.name}`: {row.what}" for row in ROWS]
    write(seeds_table(entries, {}, SETS), layout.results, "table_harder",
          "Table VI: the harder world, three and four objects and randomised looks", header + notes)
