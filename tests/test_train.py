import json
import os
import shutil

import pandas as pd
import pytest

from conftest import run_cli
from roep import CPU_KERNELS

SMOKE = ["train.py", "profile=smoke", "evaluate=false"]


@pytest.fixture(scope="module")
def curriculum(smoke_run, reproduced):
    """The smoke curriculum that ./reproduce.sh --profile smoke trained (python train.py profile=smoke)."""
    return smoke_run, reproduced[2]


def test_smoke_curriculum_writes_every_stage(curriculum):
    """smoke acts by quick's groups: L1 and L2 wholly by the oracle teacher (nothing of the policy's
    own to log), L3 a third taught and half the rest explored, L4 a quarter explored."""
    run_dir, _ = curriculum
    own = {"L1": False, "L2": False, "L3": True, "L4": True}  # any episodes of the policy's own to log
    for i, stage in enumerate(["L1", "L2", "L3", "L4"]):
        out = run_dir / stage
        result = json.loads((out / "results.json").read_text())
        assert result["stage"] == stage and result["episodes"] == 32 and result["policy"] == "learned"
        assert "backbone_mixed_table160_long_cls.pt (sha256" in result["backbone_weights"]
        assert result["holdout"] == "none" and result["seed"] == 0
        assert result["replay_updates"] == 4 and result["lr"] == 1e-3 and result["resolution"] == 32
        if own[stage]:
            assert 0.0 <= result["train_accuracy"] <= 1.0
        else:
            assert result["train_accuracy"] is None and result["taught_episodes"] == 32
        assert result["wall_clock_seconds"] > 0
        expected_init = None if i == 0 else str(run_dir / ["L1", "L2", "L3"][i - 1] / "final.pt")
        assert result["init_from"] == expected_init
        assert (out / "final.pt").is_file()
        # reproduce.sh prunes a finished stage's checkpoints (test_resume: they are kept without it)
        assert not list((out / "checkpoints").glob("*.pt"))
        for metric in ("accuracy", "moves", "return", "loss_prediction", "loss_actor", "loss_baseline",
                       "episodes_per_second"):
            scalars = out / "logs" / "scalars" / f"{metric}.csv"
            if own[stage]:  # at updates that followed some of the policy's own, each after a batch of 8
                steps = list(pd.read_csv(scalars, header=None)[0])
                assert steps and set(steps) <= {8, 16, 24, 32} and steps == sorted(steps)
            else:
                assert not scalars.exists()
    assert (run_dir / "config.yaml").is_file()


def test_checkpoint_contents(curriculum):
    import torch

    state = torch.load(curriculum[0] / "L2" / "final.pt", weights_only=True)
    assert {"model", "optimizer", "rng", "episodes", "updates", "meta", "config"} <= set(state)
    # smoke's L2 is wholly taught: one update per batch of 8 parallel episodes the oracle acted
    assert state["episodes"] == 32 and state["updates"] == 32 // 8
    assert {"torch", "cuda", "numpy", "python", "scenes", "looks"} == set(state["rng"])  # looks: env.appearance
    assert state["optimizer"]["state"]  # Adam moments were saved
    assert state["replay"] is None  # the next stage starts its own replay: final.pt stays small


def test_single_stage_after_the_curriculum(curriculum, tmp_path):
    """+stage=L3 from this run's L2 model, on the CPU as asked (device=cpu); and with two renderer
    processes (env.workers=2) the same model comes out, parameter for parameter."""
    import torch

    finals = []
    for workers in (1, 2):
        run_dir = tmp_path / f"workers{workers}"
        shutil.copytree(curriculum[0] / "L2", run_dir / "L2")
        proc = run_cli(*SMOKE, "+stage=L3", "stage.episodes=16", f"run_dir={run_dir}", "device=cpu",
                       f"env.workers={workers}", "deterministic=true", timeout=300)
        assert proc.returncode == 0, proc.stderr[-3000:]
        result = json.loads((run_dir / "L3" / "results.json").read_text())
        assert result["episodes"] == 16 and result["init_from"] == str(run_dir / "L2" / "final.pt")
        assert result["device"] == "cpu" and result["render_workers"] == workers and result["device_name"]
        assert result["torch_threads"] >= 1  # a CPU run repeats bit for bit only at the same thread count
        assert torch.__version__.startswith(result["versions"]["torch"]) and result["versions"]["tensordict"]  # and versions
        assert result["cpu_capability"] == torch.backends.cpu.get_cpu_capability()
        assert result["cpu_kernels"] == {name: os.environ.get(name) for name in CPU_KERNELS}  # as roep pinned them
        assert result["framing"] == "square"
        finals.append(torch.load(run_dir / "L3" / "final.pt", weights_only=True)["model"])
    assert all(torch.equal(finals[0][k], finals[1][k]) for k in finals[0])
    # the same stage on table frames (profile.framing), rendered by the two worker processes
    run_dir = tmp_path / "table"
    shutil.copytree(curriculum[0] / "L2", run_dir / "L2")
    proc = run_cli(*SMOKE, "+stage=L3", "stage.episodes=16", f"run_dir={run_dir}", "env.workers=2",
                   "profile.framing=table", timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert json.loads((run_dir / "L3" / "results.json").read_text())["framing"] == "table"


def smoke_l3(curriculum, run_dir, *overrides) -> tuple[dict, list[int]]:
    """A 32-episode L3 from the smoke curriculum's L2 model, logged every 8 episodes: its results.json
    and the episodes at which it logged its accuracy and moves. The paper's learner but for the
    overrides, so that each setting is seen alone."""
    proc = run_cli(*SMOKE, "learner=paper", "+stage=L3", "stage.episodes=32",
                   f"init_from={curriculum[0] / 'L2' / 'final.pt'}", "learner.replay_updates=1", *overrides,
                   "profile.log_every=8", f"run_dir={run_dir}", timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads((run_dir / "L3" / "results.json").read_text())
    logged = pd.read_csv(run_dir / "L3" / "logs" / "scalars" / "moves.csv", header=None)
    return result, list(logged[0])


def test_exploration_episodes_train_only_the_prediction(curriculum, tmp_path):
    """learner.explore: that share of a stage's episodes is acted with random moves and goes to the
    prediction's replay; the logged accuracy and moves are the learned policy's alone."""
    result, logged = smoke_l3(curriculum, tmp_path / "explore", "learner.explore={L3: 0.5}")
    assert result["explore"] == 0.5 and result["explored_episodes"] == 16 and result["episodes"] == 32
    assert logged == [8, 24]  # the batches at 16 and 32 explored: nothing of theirs is logged
    baseline = run_cli(*SMOKE, "policy=passive", "+stage=L3", "stage.episodes=16", "learner.explore={L3: 0.5}",
                       f"init_from={curriculum[0] / 'L2' / 'final.pt'}", f"run_dir={tmp_path / 'passive'}")
    assert baseline.returncode == 0, baseline.stderr[-3000:]
    assert json.loads((tmp_path / "passive" / "L3" / "results.json").read_text())["explored_episodes"] == 0


def test_teacher_episodes_act_by_the_oracle_and_are_not_logged(curriculum, tmp_path):
    """learner.teacher: a stage's first episodes are acted by the oracle (the move policy imitates
    it); the logged accuracy and moves are the learned policy's own, after them."""
    result, logged = smoke_l3(curriculum, tmp_path / "teacher", "learner.teacher={L3: 0.5}", "learner.explore={L3: 0.5}")
    assert result["teacher"] == 16 and result["taught_episodes"] == 16
    assert result["explored_episodes"] == 8  # the exploration share is of the 16 episodes after the teacher's
    assert logged == [24]  # 0-16 the teacher's, 16-24 the policy's own, 24-32 explored


def test_a_stage_acted_wholly_by_the_teacher_finishes(tmp_path):
    """learner.teacher covering a whole stage: no episode is the policy's own, so there is no training
    accuracy to report (null), and the stage still saves its model and results."""
    run_dir = tmp_path / "taught"
    proc = run_cli(*SMOKE, "+stage=L1", "stage.episodes=32", "learner.teacher={L1: 1.0}", f"run_dir={run_dir}")
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads((run_dir / "L1" / "results.json").read_text())
    assert result["taught_episodes"] == 32 and result["episodes"] == 32
    assert result["train_accuracy"] is None and result["train_moves"] is None and result["train_return"] is None
    assert (run_dir / "L1" / "final.pt").is_file()
    assert "none of them its own policy's" in proc.stderr + proc.stdout


def test_actor_warmup_keeps_a_fresh_move_policy_still(curriculum, tmp_path):
    """learner.actor_warmup: in a fresh-actor stage the move policy is not updated for that share of
    its episodes (its REINFORCE term is 0 in the log), then it learns."""
    run_dir = tmp_path / "warmup"
    proc = run_cli(*SMOKE, "+stage=L3", "stage.episodes=48", f"init_from={curriculum[0] / 'L2' / 'final.pt'}",
                   "learner=paper", "learner.fresh_actor_stages=[L3]", "learner.actor_warmup=0.3333333333333333",
                   "profile.log_every=16",
                   f"run_dir={run_dir}", timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads((run_dir / "L3" / "results.json").read_text())
    assert result["fresh_actor"] and result["actor_warmup"] == 16
    actor = pd.read_csv(run_dir / "L3" / "logs" / "scalars" / "loss_actor.csv", header=None)
    assert list(actor[0]) == [16, 32, 48] and actor[1][0] == 0 and (actor[1][1:] != 0).all()


def test_single_stage_without_previous_model_fails_clearly(tmp_path):
    proc = run_cli(*SMOKE, "+stage=L3", f"run_dir={tmp_path / 'empty'}", timeout=120)
    assert proc.returncode == 2
    assert "+stage=L3 starts from the L2 model" in proc.stderr and "init_from=PATH" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_baseline_trains_only_prediction(tmp_path):
    proc = run_cli(*SMOKE, "policy=exhaustive", "+stage=L1", "stage.episodes=16", f"run_dir={tmp_path / 'b'}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads((tmp_path / "b" / "L1" / "results.json").read_text())
    assert result["policy"] == "exhaustive" and result["train_moves"] == 6.0
    loss = pd.read_csv(tmp_path / "b" / "L1" / "logs" / "scalars" / "loss_actor.csv", header=None)
    assert (loss[1] == 0).all()


def test_oracle_cannot_be_trained(tmp_path):
    proc = run_cli(*SMOKE, "policy=oracle", f"run_dir={tmp_path / 'o'}")
    assert proc.returncode == 2 and "policy=oracle is evaluation-only" in proc.stderr


def test_tensorboard_logger(tmp_path):
    proc = run_cli(*SMOKE, "logger=tensorboard", "+stage=L1", "stage.episodes=16", f"run_dir={tmp_path / 't'}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert list((tmp_path / "t" / "L1" / "logs").rglob("events.out.tfevents.*"))


def test_evaluation_cli(curriculum):
    run_dir, _ = curriculum
    proc = run_cli("-m", "roep.evaluation", str(run_dir / "L2" / "final.pt"), "--level", "L2", "--episodes", "20",
                   "--batch", "10")
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["episodes"] == 20 and 0.0 <= result["accuracy"] <= 1.0 and "backbone_mixed" in result["backbone_weights"]
    bad = run_cli("-m", "roep.evaluation", str(run_dir / "nope.pt"))
    assert bad.returncode == 2 and "does not exist" in bad.stderr and "Traceback" not in bad.stderr


def test_the_method_groups_sweep(tmp_path):
    """python train.py -m learner=paper,ours acting=paper profile=smoke: one curriculum per learner,
    each in its own folder named by the override, each with its learner's settings. The paper's acts
    its own L1 episodes (logged); ours' L1 is wholly the oracle teacher's (nothing logged)."""
    proc = run_cli("train.py", "-m", "learner=paper,ours", "acting=paper", "profile=smoke", f"outputs={tmp_path}",
                   timeout=400)
    assert proc.returncode == 0, proc.stderr[-3000:]
    import yaml

    for learner, teacher_l1 in (("paper", 0.0), ("ours", 1.0)):
        run_dir = tmp_path / "smoke" / f"acting=paper,learner={learner}" / "learned-holdout_none-seed0"
        config = yaml.safe_load((run_dir / "config.yaml").read_text())
        assert config["learner"]["teacher"]["L1"] == teacher_l1 and config["acting"]["greedy_moves"] == "argmax"
        assert json.loads((run_dir / "L4" / "results.json").read_text())["episodes"] == 32
        assert (run_dir / "L1" / "logs" / "scalars" / "accuracy.csv").exists() == (learner == "paper")
