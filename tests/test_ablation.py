"""Table V (roep.ablation): its rows add one departure each, its trained rows are valid train.py
commands, and ./reproduce.sh --ablation writes the table and summary.json's `ablation`."""
import json

import pandas as pd
import pytest
from hydra import compose, initialize_config_dir

from conftest import ROOT
from roep import ablation
from roep.choices import ACTING_DEFAULTS, NEVER_NAMED, profile_acting
from roep.config import register, validate

register()
NAMES = ["paper_rule", "teacher", "move_or_stop", "ours", "count_stop", "no_count"]


def changed(a: dict, b: dict) -> set:
    return {key for key in ACTING_DEFAULTS if a[key] != b[key]}


def test_rows_go_from_the_papers_acting_to_the_profiles_one_setting_at_a_time():
    rows = {row.name: row for row in ablation.rows("quick")}
    assert list(rows) == NAMES
    assert rows["paper_rule"].acting == rows["teacher"].acting == profile_acting("quick", "paper")
    assert rows["ours"].acting == profile_acting("quick")
    assert changed(rows["teacher"].acting, rows["move_or_stop"].acting) == {"greedy_moves"}
    assert changed(rows["move_or_stop"].acting, rows["ours"].acting) == {"stop_when_sure", "stop_when_sure_from"}
    assert changed(rows["ours"].acting, rows["count_stop"].acting) == {"stop_when_named"}
    assert rows["count_stop"].acting == profile_acting("quick", "two_objects")
    assert rows["ours"].acting["stop_when_named"] == rows["no_count"].acting["stop_when_named"] == NEVER_NAMED
    # rows that act our models otherwise than the profile write their own file; the others, eval.json
    assert [row.tag is not None for row in rows.values()] == [False, True, True, False, True, False]


@pytest.mark.parametrize("profile", ["quick", "smoke"])
def test_trained_rows_are_valid_train_commands(profile, tmp_path):
    class LayoutStub:
        outputs, results = tmp_path, tmp_path

        def __init__(self):
            self.profile = profile

        def run_dir(self, seed=0):
            return tmp_path / profile / f"learned-holdout_none-seed{seed}"

    runs = ablation.trained_runs(LayoutStub(), (0, 1, 2))
    assert [d.name for d, _ in runs] == [f"ablation_{name}-seed{s}" for name in ("paper_rule", "no_count") for s in (0, 1, 2)]
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        for directory, overrides in runs:
            cfg = compose("config", overrides=[f"profile={profile}", *overrides])
            validate(cfg)
            assert cfg.experiment == directory.name
            if directory.name.startswith("ablation_paper_rule"):  # no oracle anywhere, the paper's acting
                assert not any(cfg.learner.teacher.values()) and not any(cfg.learner.imitation.values())
                assert {key: cfg.acting[key] for key in ACTING_DEFAULTS} == profile_acting(profile, "paper")
            else:
                assert cfg.perception.fusion == "detect_inventory" and cfg.acting.stop_when_named == NEVER_NAMED
                assert {key: cfg.acting[key] for key in ACTING_DEFAULTS} == profile_acting(profile)


def test_reproduce_writes_table_v(reproduced):
    outputs, results, _ = reproduced
    summary = json.loads((results / "smoke" / "summary.json").read_text())
    table = summary["ablation"]
    assert list(table) == NAMES
    for row, cells in table.items():
        assert list(cells) == ["L1", "L2", "L3", "L4"], row
        for cell in cells.values():
            assert {"accuracy", "moves", "accuracy_sd", "moves_sd", "table_agreement", "seeds"} <= set(cell)
            assert sorted(cell["seeds"]) == ["0", "1", "2"]
            assert cell["accuracy"] == pytest.approx(sum(s["accuracy"] for s in cell["seeds"].values()) / 3)
    assert table["ours"] == {k: {key: v[key] for key in table["ours"][k]} for k, v in summary["stages"]["Final"].items()}
    csv = pd.read_csv(results / "smoke" / "table_ablation.csv")
    assert list(csv["model"].unique()) == NAMES and len(csv) == 4 * len(NAMES)
    for suffix in ("md", "tex"):
        assert "paper_rule" in (results / "smoke" / f"table_ablation.{suffix}").read_text()


def test_each_row_acted_as_it_says_and_its_cost_is_apart(reproduced):
    outputs, results, _ = reproduced
    main = outputs / "smoke" / "learned-holdout_none-seed0" / "L4"
    for row in ablation.rows("smoke"):
        found = json.loads(((main if row.training is None else outputs / "smoke" / f"ablation_{row.name}-seed0" / "L4")
                            / (f"eval_{row.tag}.json" if row.tag else "eval.json")).read_text())
        assert {key: found[key] for key in ACTING_DEFAULTS} == row.acting, row.name
    meta = json.loads((results / "smoke" / "summary.json").read_text())["meta"]
    own = sum(json.loads((main / name).read_text())["seconds"] for name in ("eval.json", "eval_oracle.json"))
    stage_evals = sum(json.loads((main.parent / s / "eval.json").read_text())["seconds"] for s in ("L1", "L2", "L3"))
    assert meta["runs"]["learned-holdout_none-seed0"]["evaluation_seconds"] == pytest.approx(own + stage_evals, abs=0.2)
    cost = meta["ablation"]
    assert sorted(cost["runs"]) == sorted(f"ablation_{n}-seed{s}" for n in ("paper_rule", "no_count") for s in (0, 1, 2))
    assert cost["total_run_seconds"] > cost["training_seconds"] > 0
