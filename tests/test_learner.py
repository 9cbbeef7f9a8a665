"""A learning rule is one replaceable object: a new one slots in through learner.name, and the stage
loop still logs, checkpoints and resumes it (with the learner's own state) without a change."""
import json

from hydra import compose, initialize_config_dir

from conftest import ROOT
from roep.checkpoint import read_checkpoint
from roep.config import register
from roep.learner import LEARNERS, ReinforceLearner

register()


class CountingLearner(ReinforceLearner):
    """The paper's rule, plus a counter of collected batches kept in the checkpoints."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.batches = 0

    def collect(self, env, progress, total):
        self.batches += 1
        return super().collect(env, progress, total)

    def state_dict(self, replay=True):
        return {**super().state_dict(replay), "batches": self.batches}

    def load_state_dict(self, state):
        super().load_state_dict(state)
        self.batches = state["batches"]


def _config(run_dir, *overrides):
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return compose("config", overrides=["profile=smoke", "+stage=L1", "stage.episodes=32", "evaluate=false",
                                            "learner=paper", "learner.name=counting", f"run_dir={run_dir}", *overrides])


def test_a_new_learning_rule_slots_in_and_resumes(monkeypatch, tmp_path):
    from roep.experiment import Experiment

    monkeypatch.setitem(LEARNERS, "counting", CountingLearner)
    run_dir = tmp_path / "run"
    Experiment(_config(run_dir)).run()
    stage = run_dir / "L1"
    assert json.loads((stage / "results.json").read_text())["learner"] == "counting"
    assert read_checkpoint(stage / "final.pt")["batches"] == 32 // 8  # smoke: 8 episodes a batch
    assert read_checkpoint(stage / "checkpoints" / "episodes_16.pt")["batches"] == 2
    assert (stage / "logs" / "scalars" / "loss_prediction.csv").read_text().count("\n") == 2  # logged at 16, 32

    # as if killed after episode 16: the loop resumes the learner's state along with everything else
    for name in ("final.pt", "results.json", "checkpoints/episodes_32.pt"):
        (stage / name).unlink()
    Experiment(_config(run_dir, "resume=true")).run()
    assert json.loads((stage / "results.json").read_text())["resumed"]
    assert read_checkpoint(stage / "final.pt")["batches"] == 4

