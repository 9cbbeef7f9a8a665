"""Where a run runs: `device=auto|cpu|cuda|cuda:N` for the network and `env.workers=N|auto` renderer
processes (train.py, evaluate.py, reproduce.sh); torch is imported only where CUDA must be asked.

The agent, its frozen backbone, the loss, the replay and evaluation run on that device; the
environment (scene sampling, rendering, episode state) stays on the CPU, and each step's frames go
to the device in one batched copy (roep.rollout). Checkpoints are read onto the CPU
(roep.checkpoint), so a model trained on a GPU loads anywhere.
"""
from __future__ import annotations

import os
import platform
import re
import subprocess
from pathlib import Path

from roep.errors import ConfigError

DEVICE_CHOICES = "auto, cpu, cuda, cuda:N"


def _cuda():
    import torch

    return torch.cuda


def check_device(spec) -> str:
    """A device spec, checked: 'auto', 'cpu' or 'cuda:N' as torch spells it; ConfigError (one line)
    for a spec that is not one of the choices, or CUDA where this machine has none, before any work.
    Only a CUDA spec imports torch (to ask it)."""
    text = str(spec).strip().lower()
    if text in ("auto", "cpu"):
        return text
    match = re.fullmatch(r"cuda(?::(\d+))?", text)
    if match is None:
        raise ConfigError(f"device={spec!r} is not valid; valid choices: {DEVICE_CHOICES}")
    cuda = _cuda()
    if not cuda.is_available():
        raise ConfigError(f"device={spec!r} is not valid here: CUDA is not available on this machine "
                          f"({_why_no_cuda()}); valid choices here: auto, cpu")
    index, count = int(match.group(1) or 0), cuda.device_count()
    if index >= count:
        raise ConfigError(f"device={spec!r} is not valid: this machine has {count} CUDA device(s); "
                          f"valid choices: auto, cpu, {', '.join(f'cuda:{i}' for i in range(count))}")
    return f"cuda:{index}"


def _why_no_cuda() -> str:
    import torch

    if torch.version.cuda is None:
        return f"torch {torch.__version__} is built without CUDA"
    return f"torch {torch.__version__} is built for CUDA {torch.version.cuda} but finds no NVIDIA GPU"


def resolve_device(spec):
    """The torch.device for a spec (see check_device); auto is CUDA's first device where torch sees one."""
    import torch

    device = check_device(spec)
    if device == "auto":
        device = "cuda:0" if _cuda().is_available() else "cpu"
    return torch.device(device)


def cpu_name() -> str:
    """The CPU's model name and core count, e.g. 'AMD EPYC 7B13 (2 cores)'."""
    name = platform.processor() or platform.machine()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        found = re.search(r"^model name\s*:\s*(.+)$", cpuinfo.read_text(errors="replace"), re.MULTILINE)
        name = found.group(1).strip() if found else name
    return f"{name} ({os.cpu_count()} cores)"


def device_name(device) -> str:
    """What a device is, for results: the GPU's name, or the CPU's."""
    import torch

    device = torch.device(device)
    if device.type == "cuda":
        return _cuda().get_device_name(device)
    return cpu_name()


# what a rerun must match, beside the CPU and the thread count, to repeat a run's tensors
RECORDED_PACKAGES = ("torch", "torchvision", "torchrl", "tensordict", "sapien", "numpy")


def package_versions() -> dict[str, str | None]:
    """The installed versions of RECORDED_PACKAGES, and of Debian's Mesa Vulkan drivers (lavapipe, which
    renders every frame on the CPU) where dpkg knows them; None where not installed or not known."""
    from importlib.metadata import PackageNotFoundError, version

    def installed(name: str) -> str | None:
        try:
            return version(name)
        except PackageNotFoundError:
            return None

    versions = {name: installed(name) for name in RECORDED_PACKAGES}
    try:
        mesa = subprocess.run(["dpkg-query", "-W", "-f=${Version}", "mesa-vulkan-drivers"], capture_output=True,
                              text=True, timeout=10)
        versions["mesa-vulkan-drivers"] = (mesa.stdout.strip() or None) if mesa.returncode == 0 else None
    except (OSError, subprocess.TimeoutExpired):
        versions["mesa-vulkan-drivers"] = None
    return versions


def where_it_runs(device, workers: int) -> dict:
    """What results record of where a run ran: the device, its name, the renderer processes, torch's
    CPU threads, the instruction set its CPU kernels use (AVX2, AVX512: they round differently), the
    kernel variables roep pins (roep.CPU_KERNELS, as this process has them) and the packages'
    versions. Another package version may round differently."""
    import torch

    from roep import cpu_kernels

    return {"device": str(device), "device_name": device_name(device), "render_workers": int(workers),
            "torch_threads": torch.get_num_threads(), "cpu_capability": torch.backends.cpu.get_cpu_capability(),
            "cpu_kernels": cpu_kernels(), "versions": package_versions()}


def available_devices() -> list[str]:
    """Every device this machine can train on: cpu, then each CUDA device."""
    cuda = _cuda()
    return ["cpu", *(f"cuda:{i}" for i in range(cuda.device_count() if cuda.is_available() else 0))]


MAX_AUTO_WORKERS = 16
MAX_AUTO_JOBS = 4


def usable_cores() -> int:
    """The cores this process may run on (a Slurm job's allocation, not the whole node's)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def check_workers(value, name: str = "env.workers") -> int | str:
    """A worker count: an integer >= 1 or 'auto'; ConfigError (one line, naming the setting) otherwise."""
    if str(value) == "auto":
        return "auto"
    if isinstance(value, bool) or not str(value).isdigit() or int(value) < 1:
        raise ConfigError(f"{name}={value!r} is not valid; it must be an integer >= 1 or auto")
    return int(value)


def resolve_workers(value, cores: int | None = None) -> int:
    """The number of renderer processes: `auto` takes one per two cores, at least two where there are
    two cores (even there two processes train 1.13-1.26x faster than one, BENCHMARKS.md), at most 16."""
    value = check_workers(value)
    if value != "auto":
        return value
    cores = cores or usable_cores()
    return 1 if cores < 2 else min(max(2, cores // 2), MAX_AUTO_WORKERS)


def resolve_jobs(value, cores: int | None = None) -> int:
    """Training runs at once (reproduce.sh --jobs): `auto` takes one per core, at most 4 (each run
    holds a few GB; on 2 cores two 1-thread runs train 1.35x faster together than one after the
    other, BENCHMARKS.md entry 28)."""
    value = check_workers(value, "--jobs")
    if value != "auto":
        return value
    return max(1, min(cores or usable_cores(), MAX_AUTO_JOBS))
