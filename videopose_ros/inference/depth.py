"""The depth stage: an object's translation measured in a registered depth image, then refined by
ICP of its model points against those depth pixels.

Per object, the pixels of its label-head mask inside its box (or, when the mask has too few, the
central half of the box) with a valid reading are back-projected. The network's viewing ray is
kept and its depth replaced by the median depth of those points plus the object's mean half
extent (a camera sees the near surface, the pose names the centre). Then a few iterations of
point-to-point ICP (nearest model point by ``scipy.spatial.cKDTree`` in the object frame, the
rigid fit by Kabsch's SVD) move the model onto the points, within a time bound per object.
Every failure keeps the RGB estimate and says why, so a bad depth image never costs a pose.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from videopose_ros.inference.frames import DepthConfig


@dataclass(frozen=True)
class ObjectModel:
    """An object's model points (M, 3, object frame, metres) with their search tree."""

    points: np.ndarray
    tree: cKDTree
    half_extent: float  # mean of the three half sizes: how far the near surface lies before the centre

    @classmethod
    def from_points(cls, points: np.ndarray) -> ObjectModel:
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if len(points) < 3 or not np.all(np.isfinite(points)):
            raise ValueError(f"model points must be at least 3 finite (x, y, z), got {points.shape}")
        return cls(points, cKDTree(points), float(np.mean(np.ptp(points, axis=0)) / 2.0))


@dataclass(frozen=True)
class DepthResult:
    rotation: np.ndarray  # 3 x 3 object -> camera
    translation: np.ndarray  # (3,)
    measured: bool  # False: the RGB estimate was kept (``reason`` says why)
    reason: str = ""  # short and fixed (a counter key): "too few depth pixels", "behind the camera"
    pixels: int = 0  # valid depth pixels found
    rms_m: float = float("nan")  # ICP's final inlier RMS distance


def valid_depth(depth: np.ndarray) -> np.ndarray:
    """Mask of usable readings: finite and positive (0 and NaN mean no reading, REP 118)."""
    return np.isfinite(depth) & (depth > 0)


def _pixel_range(box: np.ndarray, size: int, lo: float, hi: float) -> slice:
    """Pixel indices whose centres lie within [lo, hi] of the box edges (a fraction of its side)."""
    a, b = box
    side = b - a
    start = int(np.ceil(a + lo * side - 0.5))
    stop = int(np.floor(b - (1.0 - hi) * side - 0.5)) + 1
    return slice(max(0, start), min(size, max(stop, 0)))


def object_points(depth: np.ndarray, K: np.ndarray, box: np.ndarray, mask: np.ndarray | None,
                  config: DepthConfig) -> tuple[np.ndarray, str]:
    """Camera-frame points (n, 3) of an object's valid depth pixels inside ``box`` (x1 y1 x2 y2,
    pixel edges): its ``mask`` (H x W bool) where that has ``min_pixels``, else the box's central
    half. Returns the points and which pixels were used (``mask`` or ``box centre``)."""
    height, width = depth.shape
    rows = _pixel_range(box[[1, 3]], height, 0.0, 1.0)
    cols = _pixel_range(box[[0, 2]], width, 0.0, 1.0)
    region = valid_depth(depth[rows, cols])
    source = "mask"
    chosen = region & mask[rows, cols] if mask is not None else np.zeros_like(region)
    if np.count_nonzero(chosen) < config.min_pixels:
        source = "box centre"
        centre = np.zeros((height, width), dtype=bool)
        centre[_pixel_range(box[[1, 3]], height, 0.25, 0.75), _pixel_range(box[[0, 2]], width, 0.25, 0.75)] = True
        chosen = region & centre[rows, cols]
    v, u = np.nonzero(chosen)
    z = depth[rows, cols][v, u].astype(np.float64)
    u, v = u + cols.start, v + rows.start
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    points = np.stack([(u - cx) / fx * z, (v - cy) / fy * z, z], axis=1)
    if len(points) > config.max_points:
        points = points[np.linspace(0, len(points) - 1, config.max_points).astype(int)]
    return points, source


def kabsch(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rotation and translation that best map ``source`` (n, 3) onto ``target`` (n, 3) in the
    least-squares sense (Kabsch / Umeyama without scale), reflections excluded."""
    mu_s, mu_t = source.mean(axis=0), target.mean(axis=0)
    H = (source - mu_s).T @ (target - mu_t)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    return R, mu_t - R @ mu_s


def refine_with_depth(rotation: np.ndarray, translation: np.ndarray, box: np.ndarray, depth: np.ndarray,
                      K: np.ndarray, model: ObjectModel, mask: np.ndarray | None,
                      config: DepthConfig) -> DepthResult:
    """The pose of one object after the depth stage (see the module docstring)."""
    rotation = np.asarray(rotation, dtype=np.float64)
    translation = np.asarray(translation, dtype=np.float64)
    points, _ = object_points(depth, K, box, mask, config)
    if len(points) < config.min_pixels:
        return DepthResult(rotation, translation, False, "too few depth pixels", len(points))
    if translation[2] <= 1e-6 or not np.all(np.isfinite(translation)):
        return DepthResult(rotation, translation, False, "behind the camera", len(points))
    depth_z = float(np.median(points[:, 2])) + model.half_extent
    if config.ray == "points":  # the visible surface's median direction: lateral error from the depth image
        ray = np.median(points[:, :2] / points[:, 2:], axis=0)
        t = np.array([ray[0] * depth_z, ray[1] * depth_z, depth_z])
    else:  # the network's ray, the measured depth
        t = translation * (depth_z / translation[2])
    R = rotation
    rms = float("nan")
    if config.icp == "point_to_point":
        R, t, rms = _icp(R, t, points, model, config)
    return DepthResult(R, t, True, "", len(points), rms)


def _icp(R: np.ndarray, t: np.ndarray, points: np.ndarray, model: ObjectModel,
         config: DepthConfig) -> tuple[np.ndarray, np.ndarray, float]:
    """Point-to-point ICP of the observed ``points`` (camera frame) onto the model: each point is
    matched to its nearest model point (in the object frame), the pose refitted. The match radius
    starts at the object's size and shrinks to ``inlier_m``; the loop stops at the iteration
    count, the time bound or convergence."""
    deadline = time.perf_counter() + config.max_ms / 1000.0
    radius = max(4.0 * model.half_extent, 2.0 * config.inlier_m)
    rms = float("nan")
    for _ in range(config.icp_iterations):
        local = (points - t) @ R  # R^T (p - t), row by row
        distance, index = model.tree.query(local, distance_upper_bound=radius)
        inlier = np.isfinite(distance)
        if np.count_nonzero(inlier) < max(config.min_pixels // 2, 6):
            break
        rms = float(np.sqrt(np.mean(distance[inlier] ** 2)))
        matched = model.points[index[inlier]]
        if config.icp_rotation:
            R_new, t_new = kabsch(matched, points[inlier])
        else:
            R_new, t_new = R, (points[inlier] - matched @ R.T).mean(axis=0)
        step = np.linalg.norm(t_new - t)
        R, t = R_new, t_new
        radius = max(config.inlier_m, 0.5 * radius)
        if step < 1e-4 or time.perf_counter() > deadline:
            break
    return R, t, rms
