"""ROEP: robotic occlusion reasoning for efficient object existence prediction.

Importing roep pins torch's CPU kernels to AVX2 on x86 machines (CPU_KERNELS), before torch runs
anything: with oneDNN's AVX-512 kernels a run's tensors depend on the torch thread count, and a
machine with AVX-512 does not repeat one without it (BENCHMARKS.md, entry 38). A variable already
set is kept: `ONEDNN_MAX_CPU_ISA=ALL ATEN_CPU_CAPABILITY=avx512 MKL_ENABLE_INSTRUCTIONS=AVX512`
gives torch its own choice back.
"""
from __future__ import annotations

import os
import platform

# the variables oneDNN, ATen and MKL read when they first dispatch a kernel
CPU_KERNELS = {"ONEDNN_MAX_CPU_ISA": "AVX2", "ATEN_CPU_CAPABILITY": "avx2", "MKL_ENABLE_INSTRUCTIONS": "AVX2"}

# on x86 machines only: the values name x86 instruction sets
PINS_CPU_KERNELS = platform.machine().lower() in ("x86_64", "amd64")

if PINS_CPU_KERNELS:
    for name, value in CPU_KERNELS.items():
        os.environ.setdefault(name, value)


def cpu_kernels() -> dict[str, str | None]:
    """The kernel variables as this process has them (None where unset): what results record."""
    return {name: os.environ.get(name) for name in CPU_KERNELS}
