"""python -m roep.bench: the keys the performance issue names, measured in one run."""
import json
import os

import pytest
import torch

from conftest import run_cli
from roep.choices import FUSIONS
from roep import CPU_KERNELS

KEYS = ("render_fps", "render_segmentation_fps", "env_fps", "env_over_render", "backbone_ms",
        "backbone_ms_contiguous", "backbone_train_ms", "head_ms", "train_eps", "oracle_ms",
        "first_frame_s", "first_frame_with_brdf_table_s")


def test_bench_json_has_every_key():
    proc = run_cli("-m", "roep.bench", "--json", "--profile", "smoke", "--train-episodes", "16", timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads(proc.stdout)  # stdout holds the JSON object alone
    assert all(result[key] > 0 for key in KEYS), result
    # The ratio is taken before the fps are rounded to 0.1, so recomputing it from them differs in the third place.
    assert result["env_over_render"] == pytest.approx(result["env_fps"] / result["render_fps"], abs=2e-3)
    # measured in alternating rounds: the total's ratio lies within the rounds' own
    rounds = result["env_over_render_by_round"]
    assert len(rounds) > 1 and min(rounds) - 2e-3 <= result["env_over_render"] <= max(rounds) + 2e-3, result
    assert set(result["head_ms_by_fusion"]) == set(FUSIONS)
    assert result["head_ms"] == result["head_ms_by_fusion"][result["fusion"]] and result["profile"] == "smoke"
    # the scale-up keys: renderer processes, every device present, and their names
    assert set(result["env_fps_by_workers"]) >= {"1", "2"} and all(v > 0 for v in result["env_fps_by_workers"].values())
    assert result["env_fps_by_workers"]["1"] == result["env_fps"]
    assert set(result["train_eps_by_workers"]) == set(result["env_fps_by_workers"])
    assert result["train_eps_by_workers"]["1"] == result["train_eps"] and result["train_eps_by_workers"]["2"] > 0
    assert "cpu" in result["train_eps_by_device"] and set(result["devices"]) == set(result["train_eps_by_device"])
    assert result["train_eps"] == result["train_eps_by_device"][result["device"]] and result["render_device"]
    # the kernels it measured, as this process's own roep import pinned them (conftest)
    assert result["cpu_capability"] == torch.backends.cpu.get_cpu_capability()
    assert result["cpu_kernels"] == {name: os.environ.get(name) for name in CPU_KERNELS}


def test_bench_refuses_bad_arguments():
    bad = run_cli("-m", "roep.bench", "--profile", "fast")
    assert bad.returncode == 2 and "--profile 'fast' is not valid; valid choices: paper, quick, smoke" in bad.stderr
    bad = run_cli("-m", "roep.bench", "--train-episodes", "0")
    assert bad.returncode == 2 and "--train-episodes 0 is not valid" in bad.stderr
