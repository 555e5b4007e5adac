"""``auto``: the fastest backend and precision for this machine, from what was measured (README,
"Fast CPU inference"): OpenVINO bf16 where the CPU computes bf16 in hardware (AMX or AVX-512
BF16; 1.6x eager torch there, no AUC moved by more than 0.07), onnxruntime float32 where it does
not (bf16 is emulated and 2 to 4 times slower than float32; onnxruntime float32 was 1.37x torch),
and torch where the device is a GPU or the runtime is not installed."""

from __future__ import annotations

import importlib.util
from collections.abc import Collection
from dataclasses import dataclass

from videopose_ros.backends.names import BACKENDS, PRECISIONS, check_choice

AUTO = "auto"
#: What the node and the CLIs accept: a backend, or ``auto``.
BACKEND_CHOICES = (AUTO, *BACKENDS)
PRECISION_CHOICES = (AUTO, *PRECISIONS)
#: CPU flags (as /proc/cpuinfo names them) of hardware bf16 arithmetic.
BF16_FLAGS = ("amx_bf16", "avx512_bf16")


@dataclass(frozen=True)
class BackendChoice:
    backend: str
    precision: str
    reason: str  # why, for the log


def _installed(module: str) -> bool:
    return importlib.util.find_spec(module) is not None


def has_bf16_hardware(cpu_flags: Collection[str] | None = None) -> bool:
    """Whether the CPU computes bf16 in hardware (``cpu_flags``: default, read from /proc/cpuinfo);
    also what decides whether bf16 autocast pays for training (``schedule.bf16``)."""
    if cpu_flags is None:
        from videopose_ros.machine import cpu_description

        cpu_flags = cpu_description()["cpu_flags"]
    return any(flag in cpu_flags for flag in BF16_FLAGS)


def choose_backend(backend: str, precision: str, device: str = "cpu",
                   cpu_flags: Collection[str] | None = None) -> BackendChoice:
    """``backend`` and ``precision`` with ``auto`` replaced by this machine's best (``cpu_flags``:
    default, read from /proc/cpuinfo). An explicit choice is kept as it is."""
    check_choice("backend", backend, BACKEND_CHOICES)
    check_choice("precision", precision, PRECISION_CHOICES)
    if backend != AUTO and precision != AUTO:
        return BackendChoice(backend, precision, "as configured")
    if backend == AUTO and device != "cpu":
        return BackendChoice("torch", "float32" if precision == AUTO else precision, f"device {device}")
    bf16 = has_bf16_hardware(cpu_flags)
    hardware = "the CPU has bf16 hardware (AMX or AVX-512 BF16)" if bf16 else "the CPU has no bf16 hardware"
    if backend == AUTO:
        wanted = precision if precision != AUTO else ("bfloat16" if bf16 else "float32")
        runtime = "onnxruntime" if wanted == "float32" else "openvino"
        if not _installed(runtime):
            return BackendChoice("torch", "float32" if precision == AUTO else wanted, f"{runtime} is not installed")
        return BackendChoice(runtime, wanted, hardware)
    fast_bf16 = bf16 and backend == "openvino"
    return BackendChoice(backend, "bfloat16" if fast_bf16 else "float32", hardware)
