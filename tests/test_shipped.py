"""The shipped model (weights/roep_quick_seed0.pt): its provenance matches the file, its recorded check
figures match a fresh evaluation on the fixed test episodes, and it loads with no other file."""
import json
import shutil

import pytest

from conftest import ROOT
from roep.ship import CHECK_SETS, check_figures, sha256

SHIPPED = ROOT / "weights" / "roep_quick_seed0.pt"


@pytest.fixture(scope="module")
def provenance():
    return json.loads(SHIPPED.with_suffix(".json").read_text())


def test_provenance_describes_the_file(provenance):
    assert provenance["sha256"] == sha256(SHIPPED) and provenance["bytes"] == SHIPPED.stat().st_size
    assert provenance["profile"] == "quick" and provenance["seed"] == 0 and provenance["stage"] == "L4"
    assert provenance["trained_by"].startswith("python train.py") and len(provenance["git_commit"]) == 40
    figures = provenance["test_figures"]
    assert figures["episodes"] == 2000 and set(figures["test_sets"]) == {"L1", "L2", "L3", "L4"}


def test_recorded_figures_match_a_short_evaluation(provenance, tmp_path):
    alone = tmp_path / "model.pt"  # nothing of its run beside it
    shutil.copyfile(SHIPPED, alone)
    check = provenance["check"]
    assert check["episodes"] >= 100 and set(check["test_sets"]) == set(CHECK_SETS)
    assert check_figures(alone, CHECK_SETS, check["episodes"]) == check["test_sets"]  # evaluation is exact
    assert not list(tmp_path.glob("eval*.json"))  # the check writes nothing
