"""Checkpoints never run code: everything the project writes loads with weights_only=True, and a file
that needs more (a pickled callable, an old numpy RNG state) is refused in one line before any of it runs."""
import os

import numpy as np
import pytest
import torch

from conftest import run_cli
from roep.checkpoint import CHECKPOINT_VERSION, first_difference, read_checkpoint, rng_state, set_rng_state
from roep.errors import CheckpointError


class RunsCode:
    """Unpickling this calls os.system: what a malicious checkpoint would do."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _malicious(tmp_path):
    marker = tmp_path / "it-ran"
    path = tmp_path / "shared.pt"
    torch.save({"version": CHECKPOINT_VERSION, "model": RunsCode(marker), "config": {}, "meta": {}, "episodes": 0},
               path)
    return path, marker


def test_a_checkpoint_carrying_a_callable_is_refused_and_does_not_run(tmp_path):
    path, marker = _malicious(tmp_path)
    with pytest.raises(CheckpointError, match=r"is refused: it holds more than tensors and plain values"):
        read_checkpoint(path)
    assert not marker.exists()


@pytest.mark.parametrize("command", [["evaluate.py", "episodes=1", "checkpoint={path}"],
                                     ["train.py", "profile=smoke", "run_dir={run}", "init_from={path}"]])
def test_command_lines_refuse_it_in_one_line(tmp_path, command):
    path, marker = _malicious(tmp_path)
    proc = run_cli(*(arg.format(path=path, run=tmp_path / "run") for arg in command), timeout=60)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert f"checkpoint {path} is refused" in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert not marker.exists()


def test_rng_state_round_trips_through_a_safe_file(tmp_path):
    scenes, looks = np.random.default_rng(7), np.random.default_rng(8)
    torch.manual_seed(3)
    np.random.seed(4)
    state = rng_state(scenes, looks)
    torch.save(state, tmp_path / "rng.pt")
    expected = (torch.rand(3), np.random.rand(3), scenes.random(3), looks.random(3))
    np.random.seed(99)
    torch.manual_seed(99)
    looks.random(5)
    set_rng_state(scenes, torch.load(tmp_path / "rng.pt", weights_only=True), looks)
    again = (torch.rand(3), np.random.rand(3), scenes.random(3), looks.random(3))
    assert torch.equal(expected[0], again[0])
    assert all(np.array_equal(a, b) for a, b in zip(expected[1:], again[1:]))


def test_version_2_checkpoint_is_refused_then_upgraded(smoke_run, tmp_path):
    """Version 2 held numpy's RNG state as an ndarray; `python -m roep.checkpoint upgrade` converts a
    trusted one, and the upgraded file restores the very same RNG state."""
    state = torch.load(smoke_run / "L2" / "final.pt", weights_only=True)
    numpy = state["rng"]["numpy"]
    old = {**state, "version": 2, "rng": {**state["rng"], "numpy": (
        numpy["name"], numpy["keys"].numpy().astype(np.uint32), numpy["pos"], numpy["has_gauss"],
        numpy["cached_gaussian"])}}
    path = tmp_path / "old.pt"
    torch.save(old, path)
    with pytest.raises(CheckpointError, match=r"refused.*python -m roep.checkpoint upgrade"):
        read_checkpoint(path)
    proc = run_cli("-m", "roep.checkpoint", "upgrade", str(path))
    assert proc.returncode == 0 and f"upgraded {path} to version {CHECKPOINT_VERSION}" in proc.stdout, proc.stderr
    upgraded = read_checkpoint(path)
    assert torch.equal(upgraded["rng"]["numpy"]["keys"], numpy["keys"])
    assert all(torch.equal(upgraded["model"][k], v) for k, v in state["model"].items())
    proc = run_cli("-m", "roep.checkpoint", "upgrade", str(path))  # already version 3
    assert proc.returncode == 2 and "is not a version-2 ROEP checkpoint (version 3)" in proc.stderr


def test_every_file_the_run_wrote_loads_safely(smoke_run):
    finals = sorted(smoke_run.glob("L*/final.pt"))
    assert len(finals) == 4
    for path in finals:
        assert torch.load(path, weights_only=True)["version"] == CHECKPOINT_VERSION


def test_first_difference_counts_a_setting_a_run_predates_as_what_it_did_then():
    """A setting the saved config lacks is the same where the current value is off or what runs
    before the setting did (perception.move_input=memory); any other value is a difference."""
    saved = {"seed": 0, "perception": {"fusion": "concat"}, "learner": {"teacher": {}}}
    assert first_difference(saved, {**saved, "perception": {"fusion": "concat", "move_input": "memory"}}) is None
    assert first_difference(saved, {**saved, "learner": {"teacher": {"L3": 0}}}) is None
    assert first_difference(saved, {**saved, "perception": {"fusion": "concat", "move_input": "memory_visual"}}) \
        == "perception.move_input"
    assert first_difference(saved, {**saved, "learner": {"teacher": {"L3": 0.5}}}) == "learner.teacher.L3"
    assert first_difference(saved, {**saved, "seed": 1}) == "seed"
    assert first_difference(saved, {**saved, "learner": {"teacher": {}, "entropy": 0.0}}) is None  # off
    assert first_difference(saved, {**saved, "learner": {"teacher": {}, "entropy": 0.01}}) == "learner.entropy"
