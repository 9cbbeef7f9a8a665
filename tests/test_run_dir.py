"""The run lands in Hydra's output directory however it is set: run_dir=, hydra.run.dir=, or
hydra.sweep.dir/subdir under -m; Hydra's own files (.hydra/) go with it."""
import json

from conftest import run_cli

TINY = ["train.py", "profile=smoke", "+stage=L1", "stage.episodes=8", "evaluate=false"]


def _ran_in(directory):
    result = json.loads((directory / "L1" / "results.json").read_text())
    assert result["episodes"] == 8 and (directory / "L1" / "final.pt").is_file()
    assert (directory / ".hydra" / "overrides.yaml").is_file()  # Hydra's record of the command, beside the run
    assert (directory / "config.yaml").is_file()


def test_run_dir_setting(tmp_path):
    proc = run_cli(*TINY, f"outputs={tmp_path / 'outputs'}", f"run_dir={tmp_path / 'mine'}")
    assert proc.returncode == 0, proc.stderr[-2000:]
    _ran_in(tmp_path / "mine")
    assert not (tmp_path / "outputs").exists()


def test_hydra_run_dir(tmp_path):
    proc = run_cli(*TINY, f"outputs={tmp_path / 'outputs'}", f"hydra.run.dir={tmp_path / 'hydra'}")
    assert proc.returncode == 0, proc.stderr[-2000:]
    _ran_in(tmp_path / "hydra")
    assert not (tmp_path / "outputs").exists()


def test_hydra_sweep_dir_and_subdir(tmp_path):
    proc = run_cli(TINY[0], "-m", *TINY[1:], "seed=0,1", f"outputs={tmp_path / 'outputs'}", f"hydra.sweep.dir={tmp_path / 'sweep'}",
                   "hydra.sweep.subdir=job_${seed}", timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    for seed in (0, 1):
        _ran_in(tmp_path / "sweep" / f"job_{seed}")
        assert json.loads((tmp_path / "sweep" / f"job_{seed}" / "L1" / "results.json").read_text())["seed"] == seed
    assert not (tmp_path / "outputs").exists()
