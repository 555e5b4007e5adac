"""The depth stage: an object's translation measured in a registered depth image, then refined by
ICP of its model points against those depth pixels.

Per object, the pixels of its label-head mask inside its box (or, when the mask has too few, the
central half of the box) with a valid reading are back-projected. The network's viewing ray is
kept and its depth replaced by the median depth of those points plus the object's mean half
extent (a camera sees the near surface, the pose names the centre). Then a few iterations of
point-to-point ICP (nearest model point in the object frame, the rigid fit by Kabsch's SVD) move
the model onto the points, within a time bound per object. Nearest points come from a lookup table
over a box around the model (``ClosestPoints``, built once per class with ``scipy.spatial.cKDTree``):
one array index per point instead of a tree search, which was most of the stage's time.
Every failure keeps the RGB estimate and says why, so a bad depth image never costs a pose.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from videopose_ros.inference.frames import DepthConfig


@dataclass(frozen=True)
class ClosestPoints:
    """Each cubic cell's nearest model point, over the model's bounding box grown by ``margin`` of
    its longest side on every side: a nearest-point query is one array lookup. The point returned
    is the one nearest the cell's centre, so its distance exceeds the true nearest distance by at
    most a cell's diagonal (``cells`` along the grown box's longest side: 2.3 mm cells for a 10 cm
    object); query points outside the box take the nearest cell on its surface."""

    origin: np.ndarray  # (3,) the box's lowest corner
    cell: float  # cell side, metres
    index: np.ndarray  # (nx, ny, nz) int32: the nearest model point of each cell

    @classmethod
    def build(cls, points: np.ndarray, cells: int = 64, margin: float = 0.25) -> ClosestPoints:
        low, high = points.min(axis=0), points.max(axis=0)
        pad = margin * float(np.max(high - low))
        low, high = low - pad, high + pad
        cell = float(np.max(high - low)) / cells
        shape = np.maximum(np.ceil((high - low) / cell).astype(int), 1)
        centres = low + (np.indices(shape).reshape(3, -1).T + 0.5) * cell
        _, index = cKDTree(points).query(centres)
        return cls(low, cell, index.reshape(shape).astype(np.int32))

    def nearest(self, query: np.ndarray) -> np.ndarray:
        """The nearest model point's index for each row of ``query`` (n, 3)."""
        cell = np.floor((query - self.origin) / self.cell).astype(np.intp)
        np.clip(cell, 0, np.array(self.index.shape) - 1, out=cell)
        return self.index[cell[:, 0], cell[:, 1], cell[:, 2]]


@dataclass(frozen=True)
class ObjectModel:
    """An object's model points (M, 3, object frame, metres) with their nearest-point table."""

    points: np.ndarray
    closest: ClosestPoints
    half_extent: float  # mean of the three half sizes: how far the near surface lies before the centre

    @classmethod
    def from_points(cls, points: np.ndarray) -> ObjectModel:
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if len(points) < 3 or not np.all(np.isfinite(points)):
            raise ValueError(f"model points must be at least 3 finite (x, y, z), got {points.shape}")
        return cls(points, ClosestPoints.build(points), float(np.mean(np.ptp(points, axis=0)) / 2.0))

    def query(self, local: np.ndarray, upper: float = float("inf")) -> tuple[np.ndarray, np.ndarray]:
        """(distance, index) of each object-frame point's nearest model point, as
        ``cKDTree.query`` gives them; distances beyond ``upper`` are infinite."""
        index = self.closest.nearest(local)
        distance = np.linalg.norm(local - self.points[index], axis=1)
        distance[distance > upper] = np.inf
        return distance, index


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
    part (``box_fraction``). Returns the points and which pixels were used (``mask`` or ``box centre``)."""
    height, width = depth.shape
    rows = _pixel_range(box[[1, 3]], height, 0.0, 1.0)
    cols = _pixel_range(box[[0, 2]], width, 0.0, 1.0)
    region = valid_depth(depth[rows, cols])
    source = "mask"
    chosen = region & mask[rows, cols] if mask is not None else np.zeros_like(region)
    if np.count_nonzero(chosen) < config.min_pixels:
        source = "box centre"
        centre = np.zeros((height, width), dtype=bool)
        lo, hi = 0.5 - config.box_fraction / 2, 0.5 + config.box_fraction / 2
        centre[_pixel_range(box[[1, 3]], height, lo, hi), _pixel_range(box[[0, 2]], width, lo, hi)] = True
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
    R, t = weighted_kabsch(source[None], target, np.ones((1, len(source))))
    return R[0], t[0]


def weighted_kabsch(source: np.ndarray, target: np.ndarray,
                    weight: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``kabsch`` for S fits at once: ``source`` (S, n, 3) onto the same ``target`` (n, 3), each
    point weighted by ``weight`` (S, n; 0 leaves it out). Returns R (S, 3, 3) and t (S, 3); a fit
    with no weight at all is meaningless (callers skip it)."""
    share = weight / np.maximum(weight.sum(axis=1), 1e-12)[:, None]
    mu_s = np.einsum("sk,ski->si", share, source)
    mu_t = share @ target
    H = np.einsum("sk,ski,skj->sij", weight, source - mu_s[:, None], target[None] - mu_t[:, None])
    U, _, Vt = np.linalg.svd(H)
    V, Ut = np.swapaxes(Vt, 1, 2), np.swapaxes(U, 1, 2)
    flip = np.sign(np.linalg.det(V @ Ut))
    flip[flip == 0] = 1.0
    D = np.repeat(np.eye(3)[None], len(source), axis=0)
    D[:, 2, 2] = flip
    R = V @ D @ Ut
    return R, mu_t - np.einsum("sij,sj->si", R, mu_s)


def near_band(points: np.ndarray, half_width: float) -> np.ndarray:
    """The points whose depth lies within ``half_width`` of the median: the object, not the table
    behind it or an occluder in front."""
    if len(points) == 0:
        return points
    median = np.median(points[:, 2])
    return points[np.abs(points[:, 2] - median) <= half_width]


def refine_with_depth(rotation: np.ndarray, translation: np.ndarray, box: np.ndarray, depth: np.ndarray,
                      K: np.ndarray, model: ObjectModel, mask: np.ndarray | None,
                      config: DepthConfig, starts: Sequence[np.ndarray] = ()) -> DepthResult:
    """The pose of one object after the depth stage (see the module docstring). ICP starts from the
    network's rotation and from each of ``starts`` (the track's last refined rotation, rotations
    spread over SO(3)); with several, they are screened on a subset of the points and the best is
    refined on all. The fit with the smallest truncated residual wins; near-ties (``config.tie``)
    go to the fit nearest the network's rotation."""
    rotation = np.asarray(rotation, dtype=np.float64)
    translation = np.asarray(translation, dtype=np.float64)
    points, _ = object_points(depth, K, box, mask, config)
    points = near_band(points, config.band * model.half_extent)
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
    if config.icp == "none":
        return DepthResult(rotation, t, True, "", len(points))
    candidates = [rotation, *(np.asarray(R0, dtype=np.float64) for R0 in starts)]
    if len(candidates) > 1:  # screen the starts cheaply on a subset of the points, refine the best
        subset = points[np.linspace(0, len(points) - 1, min(len(points), 150)).astype(int)]
        screened = _closest_good_fit(_screen(np.stack(candidates), t, subset, model, config), rotation, config.tie)
        candidates, t = [screened[0]], screened[1]
    R, t_fit, rms, _ = _icp(candidates[0], t, points, model, config)
    return DepthResult(R, t_fit, True, "", len(points), rms)


def _screen(starts: np.ndarray, t: np.ndarray, points: np.ndarray, model: ObjectModel, config: DepthConfig,
            iterations: int = 5) -> list[tuple[np.ndarray, np.ndarray, float, float]]:
    """``_icp`` from every rotation of ``starts`` (S, 3, 3) at once, ``iterations`` steps each, on
    ``points``: one nearest-point lookup and one batched SVD per step for all starts, instead of one per
    start (the Python calls, not the arithmetic, were the depth stage's cost)."""
    count, n = len(starts), len(points)
    R, T = starts.copy(), np.repeat(t[None], count, axis=0)
    radius = max(4.0 * model.half_extent, 2.0 * config.inlier_m)
    enough = max(config.min_pixels // 2, 6)
    for _ in range(iterations):
        local = np.einsum("skj,sji->ski", points[None] - T[:, None], R)  # R^T (p - t) per start
        distance, index = model.query(local.reshape(-1, 3), radius)
        inlier = np.isfinite(distance).reshape(count, n)
        live = inlier.sum(axis=1) >= enough
        if not live.any():
            break
        matched = model.points[np.where(inlier.reshape(-1), index, 0)].reshape(count, n, 3)
        R_new, T_new = weighted_kabsch(matched, points, inlier.astype(np.float64))
        R[live], T[live] = R_new[live], T_new[live]
        radius = max(config.inlier_m, 0.5 * radius)
    local = np.einsum("skj,sji->ski", points[None] - T[:, None], R)
    distance, _ = model.query(local.reshape(-1, 3))
    truncated = np.mean(np.minimum(distance.reshape(count, n), config.inlier_m) ** 2, axis=1)
    return [(R[i], T[i], float("nan"), float(truncated[i])) for i in range(count)]


def _closest_good_fit(fits: list[tuple[np.ndarray, np.ndarray, float, float]], rotation: np.ndarray,
                      tolerance: float = 0.1) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Of the fits whose truncated residual is within ``tolerance`` (relative) of the best, the one
    whose rotation is nearest ``rotation``: the depth image decides how well a pose fits, and where
    it cannot tell poses apart (a box turned half a turn fits its depth as well), the network's
    rotation decides."""
    best = min(fit[3] for fit in fits)
    good = [fit for fit in fits if fit[3] <= best * (1.0 + tolerance) + 1e-12]
    return min(good, key=lambda fit: _angle(fit[0], rotation))


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.arccos(np.clip((np.trace(a @ b.T) - 1.0) / 2.0, -1.0, 1.0)))


def spread_rotations(count: int) -> list[np.ndarray]:
    """``count`` rotations spread evenly over SO(3) (a fixed, deterministic set: the
    super-Fibonacci spiral of Alexa, CVPR 2022)."""
    if count <= 0:
        return []
    phi, psi = np.sqrt(2.0), 1.533751168755204288118041
    i = np.arange(count) + 0.5
    s = i / count
    r, R_ = np.sqrt(s), np.sqrt(1.0 - s)
    alpha, beta = 2.0 * np.pi * i / phi, 2.0 * np.pi * i / psi
    q = np.stack([r * np.sin(alpha), r * np.cos(alpha), R_ * np.sin(beta), R_ * np.cos(beta)], axis=1)  # x y z w
    return list(Rotation.from_quat(q).as_matrix())


def _icp(R: np.ndarray, t: np.ndarray, points: np.ndarray, model: ObjectModel,
         config: DepthConfig) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Point-to-point ICP of the observed ``points`` (camera frame) onto the model: each point is
    matched to its nearest model point (in the object frame), the pose refitted. The match radius
    starts at the object's size and shrinks to ``inlier_m``; the loop stops at the iteration
    count, the time bound or convergence. Returns the pose, the inlier RMS and the truncated
    residual (mean of min(d, inlier_m)^2 over all points) that ranks fits from different starts."""
    deadline = time.perf_counter() + (config.max_ms / 1000.0 if config.max_ms is not None else float("inf"))
    radius = max(4.0 * model.half_extent, 2.0 * config.inlier_m)
    rms = float("nan")
    for _ in range(config.icp_iterations):
        local = (points - t) @ R  # R^T (p - t), row by row
        distance, index = model.query(local, radius)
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
    distance, _ = model.query((points - t) @ R)
    truncated = float(np.mean(np.minimum(distance, config.inlier_m) ** 2))
    return R, t, rms, truncated
