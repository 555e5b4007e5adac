"""The part the ONNX Runtime and OpenVINO backends share: feeding the exported graphs from the
engine's torch tensors and turning their outputs back into ``FrameMaps`` and ``PoseOutput``."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np
import torch

from videopose_ros.backends.onnx_export import (
    AGE_INPUT,
    DENSE_OUTPUTS,
    MEMORY_OUTPUT,
    POSE_OUTPUTS,
    PRIOR_INPUT,
    ExportedModel,
    ExportError,
)
from videopose_ros.model import Rois, TemporalState
from videopose_ros.model.heads import PoseOutput
from videopose_ros.model.videopose import FrameMaps


def unloadable(path: object, backend: str, exc: Exception) -> ExportError:
    """The error for a graph file the runtime cannot read (damaged, truncated, another format),
    with the runtime's own reason: its last line (OpenVINO's first lines name its source files)."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    reason = lines[-1] if lines else exc.__class__.__name__
    return ExportError(f"{path}: {backend} cannot load it ({reason[:200]})")


def _array(x: torch.Tensor, dtype: type = np.float32) -> np.ndarray:
    return np.ascontiguousarray(x.detach().cpu().numpy(), dtype=dtype)


class ExportedBackend(ABC):
    """Runs ``dense.onnx`` and ``objects.onnx`` of an export folder; subclasses say how."""

    name: str

    def __init__(self, exported: ExportedModel, dense_graph: str = "dense") -> None:
        """``dense_graph``: ``dense``, or ``dense_int8`` for the quantised one."""
        self.exported = exported
        self.dense_graph = dense_graph
        self.config = exported.config
        self.classes = exported.classes
        self.has_memory = self.config.temporal != "none"

    @abstractmethod
    def _run(self, graph: str, feeds: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Outputs by name of graph ``dense`` or ``objects`` for ``feeds``; arrays the caller owns."""

    def encode(self, image: torch.Tensor) -> FrameMaps:
        out = self._run("dense", {"image": _array(image)})
        return FrameMaps(*(torch.from_numpy(out[name]) for name in DENSE_OUTPUTS), image=image)

    def objects(self, maps: FrameMaps, rois: Rois, K: torch.Tensor, camera_pose: torch.Tensor,
                state: TemporalState | None) -> tuple[PoseOutput, TemporalState]:
        boxes = _array(rois.boxes)
        pose_rows = camera_pose[rois.batch_index]
        feeds = {
            "conv5": _array(maps.conv5), "depth_features": _array(maps.depth_features),
            "depth_coarse": _array(maps.depth_coarse), "boxes": boxes,
            "class_ids": _array(rois.class_ids, np.int64), "K": _array(K), "camera_pose": _array(camera_pose),
        }
        if self.config.object_crop:
            feeds["image"] = _array(maps.image)
        if self.has_memory:
            if state is None or state.memory is None:  # no history: zero memory, as eager torch
                cfg = self.config
                feeds["memory"] = np.zeros((len(boxes), cfg.memory_channels, cfg.roi_size, cfg.roi_size), np.float32)
                feeds["prev_boxes"], feeds["prev_camera_pose"] = boxes, _array(pose_rows)
            else:
                feeds["memory"] = _array(state.memory)
                feeds["prev_boxes"], feeds["prev_camera_pose"] = _array(state.boxes), _array(state.camera_pose)
            if self.config.tz_prior:  # zeros: no previous depth
                known = state is not None and state.translation is not None
                feeds[PRIOR_INPUT] = _array(state.translation) if known else np.zeros((len(boxes), 3), np.float32)
            if self.config.tz_prior_age:  # zeros: no estimates behind the prior
                known = state is not None and state.estimates is not None
                feeds[AGE_INPUT] = _array(state.estimates) if known else np.zeros(len(boxes), np.float32)
        out = self._run("objects", feeds)
        pose = PoseOutput(*(torch.from_numpy(out[name]) for name in POSE_OUTPUTS))
        memory = torch.from_numpy(out[MEMORY_OUTPUT]) if self.has_memory else None
        translation = pose.translation if self.config.tz_prior else None  # arrays the caller owns
        # the count is bookkeeping, not a graph output: this step's estimate is one more
        estimates = torch.from_numpy(feeds[AGE_INPUT] + 1.0) if self.config.tz_prior_age else None
        return pose, TemporalState(memory, rois.boxes, pose_rows, translation, estimates)
