"""The engine's plain data types: a frame in, an external 2D box, an object pose out, the engine's
settings. No torch here: message adapters, bag tools and ``videopose --help`` import this module
without paying for torch's import."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DEFAULT_MIN_AREA = 30  # label-head proposals: fewest pixels at the model input (320x240: a 6x5 patch)


@dataclass(frozen=True)
class ExternalBox:
    """A 2D detection from another detector: class name, box x1 y1 x2 y2 in the input image's
    pixels (edges: a box over pixels 10..20 is [9.5, 20.5]) and a score."""

    class_name: str
    box: np.ndarray
    score: float = 1.0


@dataclass
class EngineFrame:
    rgb: np.ndarray  # H x W x 3 uint8, RGB
    K: np.ndarray  # 3 x 3 of this image
    stamp: float  # seconds
    camera_pose: np.ndarray | None = None  # 4 x 4 world -> camera; None: no odometry
    boxes: list[ExternalBox] | None = None  # None: ROIs from the label head


@dataclass(frozen=True)
class ObjectPose:
    class_id: int  # 1-based, the line of classes.txt
    class_name: str
    track_id: int  # stable while the object's memory lives
    rotation: np.ndarray  # 3 x 3, object -> camera
    quaternion: np.ndarray  # (w, x, y, z)
    translation: np.ndarray  # (3,) metres, camera frame
    box: np.ndarray  # (4,) x1 y1 x2 y2 in the input image's pixels (edges)
    score: float

    @property
    def matrix(self) -> np.ndarray:
        out = np.eye(4)
        out[:3, :3], out[:3, 3] = self.rotation, self.translation
        return out


@dataclass(frozen=True)
class EngineConfig:
    min_score: float = 0.0  # proposals / external boxes below this are dropped
    max_gap_s: float = 1.0  # a longer gap between frames resets the memory
    max_absent: int = 5  # frames a track may be missing before its memory is dropped
    min_iou: float = 0.1  # box overlap that continues a track
    min_area: int = DEFAULT_MIN_AREA  # proposal components smaller than this (model-input pixels) are ignored
    max_per_class: int | None = 1  # proposals per class (YCB-Video shows each class once)
