"""python -m roep.compare: settings side by side over seeds, and two reproductions' figures value for value."""
import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from conftest import ROOT


def test_same_figures_compares_every_figure_but_the_times(tmp_path):
    """python -m roep.compare summaries: a rerun that took other times has the same figures; one
    changed accuracy is named by its path."""
    summary = {"stages": {"Final": {"L4": {"accuracy": 0.9867, "moves": 0.85}}},
               "meta": {"profile": "quick", "wall_clock_seconds": 100.0, "runs": {"a": {"seconds": 1.0}}}}
    rerun = json.loads(json.dumps(summary))
    rerun["meta"].update(wall_clock_seconds=200.0, runs={"a": {"seconds": 2.0}})
    changed = json.loads(json.dumps(rerun))
    changed["stages"]["Final"]["L4"]["accuracy"] = 0.9866
    for name, content in (("committed", summary), ("rerun", rerun), ("changed", changed)):
        (tmp_path / name).mkdir()
        (tmp_path / name / "summary.json").write_text(json.dumps(content))
    compare = [sys.executable, "-m", "roep.compare", "summaries"]
    same = subprocess.run([*compare, tmp_path / "committed", tmp_path / "rerun"], cwd=ROOT, capture_output=True, text=True)
    assert same.returncode == 0 and "all 3 values agree" in same.stdout
    differ = subprocess.run([*compare, tmp_path / "committed", tmp_path / "changed"], cwd=ROOT, capture_output=True,
                            text=True)
    assert differ.returncode == 1 and "stages/Final/L4/accuracy: 0.9867 != 0.9866" in differ.stdout
    absent = subprocess.run([*compare, tmp_path / "committed", tmp_path / "nowhere"], cwd=ROOT, capture_output=True,
                            text=True)
    assert absent.returncode == 2 and "nowhere/summary.json does not exist" in absent.stderr


def _evaluated(run: Path, seed: int, accuracy: float, moves: float, episodes: int = 100):
    (run / "L4").mkdir(parents=True)
    cell = {"accuracy": accuracy, "moves": moves, "table_agreement": 0.9}
    (run / "L4" / "eval.json").write_text(json.dumps({"seed": seed, "test_episodes": episodes,
                                                      "test_sets": {"L4": cell, "L3": cell}}))


def test_compare_runs_puts_settings_side_by_side_over_seeds(tmp_path):
    """python -m roep.compare runs: a setting is a run folder less its seed; each row is its mean and
    spread over seeds, with every seed's own figures; runs on other episode counts are refused."""
    for learner, accuracies in (("paper", (0.90, 0.94)), ("ours", (0.98, 0.98))):
        for seed, accuracy in enumerate(accuracies):
            _evaluated(tmp_path / "smoke" / f"learner={learner}" / f"learned-holdout_none-seed{seed}", seed, accuracy,
                       1.0 + seed)
    out = tmp_path / "table.csv"
    proc = subprocess.run([sys.executable, "-m", "roep.compare", "runs", tmp_path, "--csv", out], cwd=ROOT,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    table = pd.read_csv(out).set_index(["setting", "test_set"])
    paper = table.loc[("smoke/learner=paper/learned-holdout_none", "L4")]
    assert paper["seeds"] == 2 and paper["accuracy"] == pytest.approx(92.0) and paper["accuracy_sd"] == pytest.approx(2.0)
    assert paper["moves"] == pytest.approx(1.5) and paper["seed 1"] == "94.00 / 2.000"
    assert table.loc[("smoke/learner=ours/learned-holdout_none", "L3")]["accuracy_sd"] == pytest.approx(0.0)
    _evaluated(tmp_path / "smoke" / "learner=ours" / "learned-holdout_none-seed2", 2, 0.97, 1.0, episodes=50)
    mixed = subprocess.run([sys.executable, "-m", "roep.compare", "runs", tmp_path], cwd=ROOT, capture_output=True, text=True)
    assert mixed.returncode == 2 and "evaluated on 100 and 50 episodes" in mixed.stderr
    named = subprocess.run([sys.executable, "-m", "roep.compare", "runs",  # run directories named one by one
                            *(tmp_path / "smoke" / "learner=paper" / f"learned-holdout_none-seed{s}" for s in (0, 1)),
                            "--csv", out], cwd=ROOT, capture_output=True, text=True)
    assert named.returncode == 0, named.stderr
    alone = pd.read_csv(out).set_index(["setting", "test_set"]).loc[
        (str(tmp_path / "smoke" / "learner=paper" / "learned-holdout_none"), "L4")]
    assert alone["seeds"] == 2 and alone["accuracy"] == pytest.approx(92.0)
    none = subprocess.run([sys.executable, "-m", "roep.compare", "runs", tmp_path / "smoke", "--stage", "L2"], cwd=ROOT,
                          capture_output=True, text=True)
    assert none.returncode == 2 and "no evaluated run (L2/eval.json)" in none.stderr
