import os
import subprocess
import sys
from pathlib import Path

import pytest

import roep  # noqa: F401  (first: it pins torch's CPU kernels, roep/__init__.py, before any test's torch runs)

ROOT = Path(__file__).resolve().parents[1]

if "PYTEST_XDIST_WORKER_COUNT" in os.environ:
    # the workers share the cores: torch in each (and in the commands the tests start) takes its share
    os.environ.setdefault("OMP_NUM_THREADS",
                          str(max(1, (os.cpu_count() or 1) // int(os.environ["PYTEST_XDIST_WORKER_COUNT"]))))


@pytest.fixture(scope="package")  # the tests folder: built once for the whole run
def renderer():
    from roep.env import TabletopRenderer

    return TabletopRenderer(256)


@pytest.fixture(scope="package")  # the tests folder: built once for the whole run
def small_renderer():
    from roep.env import TabletopRenderer

    return TabletopRenderer(32)


def run_cli(*args, env=None, timeout=120):
    """Run `python args...` from the project root; returns the CompletedProcess."""
    full_env = {**os.environ, **(env or {})}
    return subprocess.run([sys.executable, *args], cwd=ROOT, env=full_env, capture_output=True, text=True,
                          timeout=timeout)


def pytest_collection_modifyitems(items):
    """Under pytest-xdist (`make test`: --dist loadgroup), the tests that read the smoke reproduction
    share one worker, so that the reproduction is run once, not once per worker."""
    for item in items:
        if {"reproduced", "smoke_run"} & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.xdist_group("smoke_reproduction"))


@pytest.fixture(scope="package")  # the tests folder: built once for the whole run
def reproduced(tmp_path_factory):
    """./reproduce.sh --profile smoke --jobs 2 --ablation end to end, into temporary folders; (outputs, results, process)."""
    base = tmp_path_factory.mktemp("reproduce")
    outputs, results = base / "outputs", base / "results"
    proc = subprocess.run(["./reproduce.sh", "--profile", "smoke", "--jobs", "2", "--ablation"], cwd=ROOT, capture_output=True, text=True,
                          timeout=900, env={**os.environ, "ROEP_OUTPUTS": str(outputs), "ROEP_RESULTS": str(results)})
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    return outputs, results, proc


@pytest.fixture(scope="package")  # the tests folder: built once for the whole run
def smoke_run(reproduced):
    """The main smoke curriculum's run directory (python train.py profile=smoke)."""
    return reproduced[0] / "smoke" / "learned-holdout_none-seed0"


@pytest.fixture(scope="module")
def named_weights(tmp_path_factory):
    """(tests of the perception heads) A random backbone file that keeps a (random) pretraining classifier, as roep.pretrain saves one."""
    import torch

    from roep.objects import NAMES
    from roep.pretrain import SegmentationNet

    torch.manual_seed(3)
    path = tmp_path_factory.mktemp("named") / "backbone.pt"
    classes = len(NAMES) + 1
    torch.save({"backbone": SegmentationNet().backbone_state(),
                "classifier": {"weight": torch.randn(classes, 128, 1, 1), "bias": torch.randn(classes)}}, path)
    return str(path)
