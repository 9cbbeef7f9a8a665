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


class RateLearner(ReinforceLearner):
    """The paper's rule, noting the move policy's and the model's learning rates at every batch."""

    rates: list = []

    def collect(self, env, progress, total):
        step = super().collect(env, progress, total)
        RateLearner.rates.append((progress["episodes"], self.optimizer.param_groups[1]["lr"],
                                  self.optimizer.param_groups[0]["lr"]))
        return step


def test_the_move_policy_rate_falls_to_zero_over_the_annealed_share(monkeypatch, tmp_path):
    from roep.experiment import Experiment

    monkeypatch.setitem(LEARNERS, "counting", RateLearner)
    RateLearner.rates = []
    run_dir = tmp_path / "run"
    Experiment(_config(run_dir, "learner.actor_anneal.L1=0.5", "learner.actor_lr=0.004")).run()
    assert json.loads((run_dir / "L1" / "results.json").read_text())["actor_anneal"] == 0.5
    # smoke: 8 episodes a batch, so the rates at 0, 8, 16, 24 of 32 episodes; the last 16 anneal
    assert [round(actor, 6) for _, actor, _ in RateLearner.rates] == [0.004, 0.004, 0.004, 0.002]
    assert {model for *_, model in RateLearner.rates} == {1e-3}  # the model's own rate stays (smoke's lr)
