"""ROEP: robotic occlusion reasoning for efficient object existence prediction.

Importing roep pins torch's CPU kernels to AVX2 on x86 machines (CPU_KERNELS), before torch runs
anything: with oneDNN's AVX-512 kernels a run's tensors depend on the torch thread count, and a
machine with AVX-512 does not repeat one without it (BENCHMARKS.md, session 38). A variable already
set is kept: `ONEDNN_MAX_CPU_ISA=ALL ATEN_CPU_CAPABILITY=avx512 MKL_ENABLE_INSTRUCTIONS=AVX512`
gives torch its own choice back.
"""
import os
import platform

# the variables oneDNN, ATen and MKL read when they first dispatch a kernel
CPU_KERNELS = {"ONEDNN_MAX_CPU_ISA": "AVX2", "ATEN_CPU_CAPABILITY": "avx2", "MKL_ENABLE_INSTRUCTIONS": "AVX2"}

if platform.machine().lower() in ("x86_64", "amd64"):
    for name, value in CPU_KERNELS.items():
        os.environ.setdefault(name, value)
