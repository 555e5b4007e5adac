"""A picture of estimated poses on the camera image: each object's box (its extents) projected as
a wireframe, its axes (x red, y green, z blue) and a label with class, track and score."""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from videopose_ros.geometry import project
from videopose_ros.inference.frames import ObjectPose

AXIS_M = 0.05
_EDGES = [(0, 1), (0, 2), (0, 4), (1, 3), (1, 5), (2, 3), (2, 6), (3, 7), (4, 5), (4, 6), (5, 7), (6, 7)]


def _corners(extent: np.ndarray) -> np.ndarray:
    h = np.asarray(extent, dtype=np.float64) / 2
    return np.array([[x, y, z] for x in (-h[0], h[0]) for y in (-h[1], h[1]) for z in (-h[2], h[2])])


def draw_pose(image: np.ndarray, K: np.ndarray, matrix: np.ndarray, extent: np.ndarray | None,
              colour: tuple[int, int, int], text: str | None = None) -> None:
    """Draw one object pose (object -> camera) in place on an RGB image."""
    R, t = matrix[:3, :3], matrix[:3, 3]
    if t[2] <= 0.01:
        return
    if extent is not None:
        corners = _corners(extent) @ R.T + t
        if (corners[:, 2] > 0.01).all():
            uv = project(corners, K).round().astype(int)
            for a, b in _EDGES:
                cv2.line(image, tuple(uv[a]), tuple(uv[b]), colour, 1, cv2.LINE_AA)
    axes = np.vstack([np.zeros(3), np.eye(3) * AXIS_M]) @ R.T + t
    if (axes[:, 2] > 0.01).all():
        uv = project(axes, K).round().astype(int)
        for i, axis_colour in enumerate(((255, 0, 0), (0, 255, 0), (0, 0, 255))):
            cv2.line(image, tuple(uv[0]), tuple(uv[i + 1]), axis_colour, 2, cv2.LINE_AA)
        if text:
            cv2.putText(image, text, (int(uv[0][0]) + 4, int(uv[0][1]) - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.35, colour, 1,
                        cv2.LINE_AA)


def draw_overlay(rgb: np.ndarray, K: np.ndarray, poses: Sequence[ObjectPose], extents: dict[str, np.ndarray],
                 truth: Sequence[tuple[str, np.ndarray]] = ()) -> np.ndarray:
    """A copy of ``rgb`` with the estimates (yellow) and optional ground truth (class, 4 x 4;
    white) drawn."""
    out = np.ascontiguousarray(rgb).copy()
    for name, matrix in truth:
        draw_pose(out, K, matrix, extents.get(name), (255, 255, 255))
    for pose in poses:
        draw_pose(out, K, pose.matrix, extents.get(pose.class_name), (255, 220, 0),
                  f"{pose.class_name[4:]} #{pose.track_id} {pose.score:.2f}")
    return out
