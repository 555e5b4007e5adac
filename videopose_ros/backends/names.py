"""Names of the backends and precisions, the choice check and the core count: what the command
line and the backend choice need, without torch."""

from __future__ import annotations

import os

#: The backends ``PoseEstimator.from_checkpoint`` and the node accept.
BACKENDS = ("torch", "onnxruntime", "openvino")
#: Numeric precisions: ``bfloat16`` runs torch under autocast and OpenVINO with its bf16 hint;
#: ``int8`` runs the statically quantised dense graph on onnxruntime or OpenVINO.
PRECISIONS = ("float32", "bfloat16", "int8")


def available_cores() -> int:
    """CPU cores this process may run on (its affinity mask, which containers and taskset narrow)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def check_choice(name: str, value: str, allowed: tuple[str, ...]) -> str:
    if value not in allowed:
        raise ValueError(f"{name} must be one of {', '.join(allowed)}, got {value!r}")
    return value
