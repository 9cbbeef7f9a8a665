"""device=auto|cpu|cuda|cuda:N: the choice, its refusal where CUDA is absent, and checkpoints that
load on another device than the one that saved them; torch's CPU kernels pinned by importing roep."""
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from roep import PINS_CPU_KERNELS
from roep.errors import ConfigError


@pytest.fixture
def no_cuda(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)


@pytest.fixture
def one_gpu(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 1)


def test_cpu_and_auto_without_cuda(no_cuda):
    from roep.devices import check_device, resolve_device

    assert check_device("cpu") == "cpu" and check_device("CPU") == "cpu" and check_device("auto") == "auto"
    assert resolve_device("auto") == torch.device("cpu") and resolve_device("cpu") == torch.device("cpu")


def test_cuda_is_refused_where_there_is_none(no_cuda):
    from roep.devices import check_device

    for spec in ("cuda", "cuda:0"):
        with pytest.raises(ConfigError, match=rf"device='{spec}' is not valid here: CUDA is not available on this "
                                              r"machine \(torch .*\); valid choices here: auto, cpu$"):
            check_device(spec)


def test_cuda_devices_are_counted(one_gpu):
    from roep.devices import check_device, resolve_device

    assert resolve_device("auto") == torch.device("cuda:0")
    assert check_device("cuda") == "cuda:0" and check_device("cuda:0") == "cuda:0"
    with pytest.raises(ConfigError, match=r"device='cuda:1' is not valid: this machine has 1 CUDA device\(s\); "
                                          r"valid choices: auto, cpu, cuda:0$"):
        check_device("cuda:1")


@pytest.mark.parametrize("spec", ["gpu", "cuda:x", "mps", ""])
def test_unknown_devices_name_the_choices(spec):
    from roep.devices import check_device

    with pytest.raises(ConfigError, match=r"is not valid; valid choices: auto, cpu, cuda, cuda:N$"):
        check_device(spec)


def test_reproduce_refuses_cuda_without_it(no_cuda, capsys):
    from roep.reproduce import main

    assert main(["--profile", "smoke", "--device", "cuda", "--check"]) == 2
    assert "device='cuda' is not valid here: CUDA is not available" in capsys.readouterr().err
    assert main(["--profile", "smoke", "--workers", "0", "--check"]) == 2
    assert main(["--profile", "smoke", "--device", "cpu", "--workers", "auto", "--check"]) == 0


def saved_as_if_on_cuda(path, content: dict) -> None:
    """torch.save with every storage tagged 'cuda:0', as a GPU machine writes it (no GPU needed)."""
    import torch.serialization as serialization

    from roep.checkpoint import save_checkpoint

    tagged = [(0, lambda storage: "cuda:0", lambda storage, location: None), *serialization._package_registry]
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(serialization, "_package_registry", tagged)
        save_checkpoint(path, **content)


def test_a_checkpoint_saved_on_cuda_loads_on_the_cpu(tmp_path, no_cuda):
    from roep.checkpoint import load_agent, read_checkpoint

    shipped = read_checkpoint("weights/roep_quick_seed0.pt")
    path = tmp_path / "from_gpu.pt"
    saved_as_if_on_cuda(path, {k: v for k, v in shipped.items() if k != "version"})
    with pytest.raises(RuntimeError, match="CUDA"):  # the file really holds CUDA storages
        torch.load(path, weights_only=True)
    state = read_checkpoint(path)  # mapped onto the CPU
    assert all(t.device.type == "cpu" for t in state["model"].values())
    assert all(torch.equal(state["model"][k], v) for k, v in shipped["model"].items())
    agent, _ = load_agent(path, device="cpu")
    assert agent.device == torch.device("cpu") and agent.initial_memory(3).device == torch.device("cpu")
    assert all(p.device.type == "cpu" for p in agent.parameters())


def test_autocast_backbone_gives_float32_features_close_to_full_precision():
    """perception.autocast: the frozen convolutions in half precision (bfloat16 on the CPU), the
    features still float32 and near the full-precision ones; off by default."""
    from roep.modules.perception import Backbone

    full, half = Backbone("random", 64), Backbone("random", 64, autocast=True)
    assert not full.autocast and full.fingerprint() != half.fingerprint()  # never shared in a FeatureMemo
    pixels = torch.randint(0, 256, (4, 3, 64, 64), dtype=torch.uint8, generator=torch.Generator().manual_seed(0))
    a, b = full(pixels), half(pixels)
    assert b.dtype == torch.float32 and a.shape == b.shape and not torch.equal(a, b)
    assert (a - b).abs().max() < 0.05 * a.abs().max()


# Skipped where an NVIDIA driver is present: there the script runs the whole GPU check (minutes of
# training and evaluation), which is its purpose, not a test of its one-line answer.
@pytest.mark.skipif(__import__("shutil").which("nvidia-smi") is not None,
                    reason="an NVIDIA driver is here: the script would run the whole GPU check")
def test_gpu_check_says_there_is_no_gpu_in_one_line():
    from conftest import ROOT

    proc = subprocess.run(["./scripts/gpu_check.sh"], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout.strip().splitlines() == [
        "gpu_check: no NVIDIA GPU on this machine (nvidia-smi finds none); nothing to check"]


def cpu_has_avx2() -> bool:
    cpuinfo = Path("/proc/cpuinfo")
    return cpuinfo.is_file() and " avx2" in cpuinfo.read_text()


# Skipped off x86 (roep pins nothing there) and on an x86 CPU without AVX2 (torch cannot run AVX2 kernels there)
@pytest.mark.skipif(not PINS_CPU_KERNELS or not cpu_has_avx2(),
                    reason="roep pins torch's CPU kernels to AVX2 on x86 machines, which needs a CPU with AVX2")
def test_importing_roep_pins_the_cpu_kernels_unless_they_are_already_set():
    """A fresh process that imports roep runs torch's kernels at AVX2 (and oneDNN's and MKL's are told
    so); a variable its environment sets already is kept."""
    from roep import CPU_KERNELS

    code = "import os, roep, torch; print(torch.backends.cpu.get_cpu_capability(), *(os.environ[n] for n in roep.CPU_KERNELS))"
    clean = {k: v for k, v in os.environ.items() if k not in CPU_KERNELS}

    def run(**env):
        proc = subprocess.run([sys.executable, "-c", code], env={**clean, **env}, capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stderr[-2000:]
        return proc.stdout.split()

    assert run() == ["AVX2", *CPU_KERNELS.values()]
    assert run(ATEN_CPU_CAPABILITY="default") == ["DEFAULT", CPU_KERNELS["ONEDNN_MAX_CPU_ISA"], "default",
                                                 CPU_KERNELS["MKL_ENABLE_INSTRUCTIONS"]]
