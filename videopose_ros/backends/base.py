"""What the engine needs from an inference backend: the dense part and the per-object part of
``VideoPose.step``, on torch tensors, whatever runs them underneath."""

from __future__ import annotations

import os
from typing import Protocol

import torch

from videopose_ros.model import Rois, TemporalState
from videopose_ros.model.config import ModelConfig
from videopose_ros.model.heads import PoseOutput
from videopose_ros.model.videopose import FrameMaps

#: The backends ``PoseEstimator.from_checkpoint`` and the node accept.
BACKENDS = ("torch", "onnxruntime", "openvino")
#: Numeric precisions: ``bfloat16`` runs torch under autocast and OpenVINO with its bf16 hint;
#: ``int8`` runs the statically quantised dense graph on onnxruntime or OpenVINO.
PRECISIONS = ("float32", "bfloat16", "int8")


class InferenceBackend(Protocol):
    """``encode`` is ``VideoPose.encode``; ``objects`` is ``VideoPose.temporal_step`` for one image
    (batch 1): ROI Align, memory warp, temporal block and heads. Results are float32 CPU tensors
    (or on the backend's device)."""

    name: str
    config: ModelConfig
    has_memory: bool

    def encode(self, image: torch.Tensor) -> FrameMaps: ...

    def objects(self, maps: FrameMaps, rois: Rois, K: torch.Tensor, camera_pose: torch.Tensor,
                state: TemporalState | None) -> tuple[PoseOutput, TemporalState]: ...

    def wait_until_compiled(self) -> None:
        """Block until graphs compiled in the background are ready (OpenVINO's per-count ones)."""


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
