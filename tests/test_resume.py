"""Interrupted runs resume exactly; damaged or foreign checkpoints are detected; work is never lost."""
import json
import shutil
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest
import torch

from conftest import ROOT, run_cli

# smoke's L1 is wholly the oracle teacher's, which logs no accuracy to compare: here it is the policy's
STAGE = ["train.py", "profile=smoke", "learner.teacher.L1=0.0", "+stage=L1", "stage.episodes=192", "evaluate=false", "deterministic=true"]


def _rows(run_dir, key="accuracy"):
    return pd.read_csv(run_dir / "L1" / "logs" / "scalars" / f"{key}.csv", header=None)


def _checkpoints_from(run_dir, episodes: int) -> list:
    found = (run_dir / "L1" / "checkpoints").glob("episodes_*.pt")
    return [p for p in found if int(p.stem.split("_")[1]) >= episodes]


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("straight") / "run"
    proc = run_cli(*STAGE, f"run_dir={run_dir}", timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    kept = sorted(p.name for p in (run_dir / "L1" / "checkpoints").glob("*.pt"))
    assert kept == ["episodes_176.pt", "episodes_192.pt"]  # every 16 episodes, the last 2 kept
    # a checkpoint holds the replay, which resuming the stage needs; final.pt does not (the next stage
    # starts its own replay), so it stays small
    assert torch.load(run_dir / "L1" / "checkpoints" / "episodes_192.pt", weights_only=True)["replay"] is not None
    assert torch.load(run_dir / "L1" / "final.pt", weights_only=True)["replay"] is None
    return run_dir


def test_sigkill_then_resume_matches_an_uninterrupted_run(uninterrupted, tmp_path):
    run_dir = tmp_path / "run"
    job = subprocess.Popen([sys.executable, *STAGE, f"run_dir={run_dir}"], cwd=ROOT, stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
    deadline = time.time() + 240
    while time.time() < deadline and not _checkpoints_from(run_dir, 64):
        time.sleep(0.1)
    job.send_signal(signal.SIGKILL)  # in the middle of the stage, no chance to clean up
    job.wait()
    assert not (run_dir / "L1" / "results.json").exists(), "the run finished before it was killed"
    refused = run_cli(*STAGE, f"run_dir={run_dir}")
    assert refused.returncode == 2 and "resume=true continues it" in refused.stderr

    proc = run_cli(*STAGE, f"run_dir={run_dir}", "resume=true", timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    resumed_at = int((proc.stdout + proc.stderr).split("(episode ")[1].split(")")[0])
    assert 0 < resumed_at < 192
    result = json.loads((run_dir / "L1" / "results.json").read_text())
    assert result["episodes"] == 192 and result["updates"] == 192 // 16 and result["resumed"]
    steps = list(_rows(run_dir)[0])
    assert steps == list(range(16, 193, 16))  # no row missing, none duplicated
    # rows up to the checkpoint come from the killed run, the rest from the resumed one: both equal
    # the uninterrupted run's (so two runs with the same seed give identical metrics, too)
    for key in ("accuracy", "moves", "loss_prediction", "loss_actor"):
        assert _rows(run_dir, key).equals(_rows(uninterrupted, key)), key
    a = torch.load(run_dir / "L1" / "final.pt", weights_only=True)["model"]
    b = torch.load(uninterrupted / "L1" / "final.pt", weights_only=True)["model"]
    assert all(torch.equal(a[k], b[k]) for k in b)


def test_damaged_checkpoints_fall_back_to_a_good_one(uninterrupted, tmp_path):
    run_dir = tmp_path / "run"
    shutil.copytree(uninterrupted, run_dir)
    (run_dir / "L1" / "results.json").unlink()  # as if killed while saving the end of the stage
    for name in ("final.pt", "checkpoints/episodes_192.pt"):
        path = run_dir / "L1" / name
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])  # cut in half
    proc = run_cli(*STAGE, f"run_dir={run_dir}", "resume=true", timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    log = proc.stdout + proc.stderr  # Hydra logs to stdout
    assert "episodes_192.pt is truncated or corrupted" in log
    assert "resuming from" in log and "episodes_176.pt (episode 176)" in log
    assert json.loads((run_dir / "L1" / "results.json").read_text())["episodes"] == 192
    assert list(_rows(run_dir)[0]) == list(range(16, 193, 16))


def test_finished_stage_is_kept_on_resume(uninterrupted, tmp_path):
    run_dir = tmp_path / "run"
    shutil.copytree(uninterrupted, run_dir)
    before = (run_dir / "L1" / "final.pt").read_bytes()
    proc = run_cli(*STAGE, f"run_dir={run_dir}", "resume=true")
    assert proc.returncode == 0 and "finished earlier, kept" in proc.stdout + proc.stderr
    assert (run_dir / "L1" / "final.pt").read_bytes() == before


@pytest.mark.parametrize("override, message", [
    ("perception.fusion=concat",
     "differs from this run in perception.fusion: it has detect_tally, this run concat"),
    ("perception.move_input=memory",
     "differs from this run in perception.move_input: it has memory_visual, this run memory"),
    ("holdout=21", "differs from this run in the holdout draw: it has holdout=none seed=0, this run holdout=21 seed=0"),
])
def test_resume_refuses_another_configuration(uninterrupted, tmp_path, override, message):
    run_dir = tmp_path / "run"
    shutil.copytree(uninterrupted, run_dir)
    proc = run_cli(*STAGE, f"run_dir={run_dir}", "resume=true", *override.split())
    assert proc.returncode == 2 and message in proc.stderr and "Traceback" not in proc.stderr


def test_init_from_refuses_another_holdout_draw(uninterrupted, tmp_path):
    proc = run_cli("train.py", "profile=smoke", "+stage=L2", "holdout=42", "seed=1",
                   f"init_from={uninterrupted / 'L1' / 'final.pt'}", f"run_dir={tmp_path / 'r'}")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "the holdout draw: it has holdout=none seed=0, this run holdout=42 seed=1" in proc.stderr


def test_a_fresh_move_policy_may_read_another_input_than_the_model_it_starts_from(uninterrupted, tmp_path):
    """perception.move_input changes the move policy's shape: a stage whose move policy starts afresh
    takes everything else from init_from; any other stage refuses it in one line."""
    start = ["train.py", "profile=smoke", "learner.teacher.L2=0.0", "+stage=L2", "stage.episodes=16", "evaluate=false",
             f"init_from={uninterrupted / 'L1' / 'final.pt'}", "perception.move_input=memory"]
    proc = run_cli(*start, f"run_dir={tmp_path / 'refused'}")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "differs from this run in perception.move_input: it has memory_visual, this run memory" in proc.stderr
    proc = run_cli(*start, "learner.fresh_actor_stages=[L2]", f"run_dir={tmp_path / 'fresh'}")
    assert proc.returncode == 0, proc.stderr[-2000:]
    trained = torch.load(tmp_path / "fresh" / "L2" / "final.pt", weights_only=True)
    source = torch.load(uninterrupted / "L1" / "final.pt", weights_only=True)
    assert trained["config"]["perception"]["move_input"] == "memory"
    assert trained["meta"]["move_input"] == "memory"
    assert trained["model"]["baseline.module.net.weight"].shape[1] < source["model"]["baseline.module.net.weight"].shape[1]


def test_read_checkpoint_names_a_missing_or_foreign_file(tmp_path):
    from roep.checkpoint import CheckpointError, read_checkpoint

    with pytest.raises(CheckpointError, match=r"checkpoint .*none\.pt does not exist"):
        read_checkpoint(tmp_path / "none.pt")
    torch.save({"model": {}}, tmp_path / "foreign.pt")
    with pytest.raises(CheckpointError, match=r"not a ROEP checkpoint \(missing version, config, meta, episodes\)"):
        read_checkpoint(tmp_path / "foreign.pt")
