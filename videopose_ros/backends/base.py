"""What the engine needs from an inference backend: the dense part and the per-object part of
``VideoPose.step``, on torch tensors, whatever runs them underneath."""

from __future__ import annotations

from typing import Protocol

import torch

from videopose_ros.model import Rois, TemporalState
from videopose_ros.model.config import ModelConfig
from videopose_ros.model.heads import PoseOutput
from videopose_ros.model.videopose import FrameMaps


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
