"""The depth stage: an object's translation measured in a registered depth image, then refined by
ICP of its model points against those depth pixels.

Per object, the pixels of its label-head mask inside its box (or, when the mask has too few, the
central half of the box) with a valid reading are back-projected. The network's viewing ray is
kept and its depth replaced by the median depth of those points plus the object's mean half
extent (a camera sees the near surface, the pose names the centre). Then a few iterations of
point-to-point ICP (nearest model point in the object frame, the rigid fit by Kabsch's SVD) move
the model onto the points, within a time bound per object. Nearest points come from a lookup table
over a box around the model (``ClosestPoints``, built once per class with ``scipy.spatial.cKDTree``):
one array index per point instead of a tree search, which was most of the stage's time. The ICP
steps of all of a frame's objects run together (``refine_objects``): one batched fit per step for
every object and start, as batched matrix products (1.45x over one object at a time on this
project's AMX machine, `docs/results/amx_object/`).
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
        _, ny, nz = self.index.shape
        np.minimum(np.maximum(cell, 0, out=cell), np.array(self.index.shape) - 1, out=cell)  # np.clip costs more
        return self.index.ravel()[(cell[:, 0] * ny + cell[:, 1]) * nz + cell[:, 2]]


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
        return _distances(local, self.points[index], upper), index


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
    """``kabsch`` for S fits at once: ``source`` (S, n, 3) onto ``target`` (S, n, 3, or n, 3 shared
    by all), each point weighted by ``weight`` (S, n; 0 leaves it out). Returns R (S, 3, 3) and
    t (S, 3); a fit with no weight at all is meaningless (callers skip it)."""
    target = np.broadcast_to(target, source.shape)
    share = (weight / np.maximum(weight.sum(axis=1), 1e-12)[:, None])[:, None]  # (S, 1, n)
    mu_s, mu_t = (share @ source)[:, 0], (share @ target)[:, 0]
    # batched matrix products rather than einsum, whose loops over these small axes were slower
    H = np.swapaxes((source - mu_s[:, None]) * weight[..., None], 1, 2) @ (target - mu_t[:, None])
    U, _, Vt = np.linalg.svd(H)
    V, Ut = np.swapaxes(Vt, 1, 2), np.swapaxes(U, 1, 2)
    flip = np.sign(np.linalg.det(V @ Ut))
    flip[flip == 0] = 1.0
    D = np.repeat(np.eye(3)[None], len(source), axis=0)
    D[:, 2, 2] = flip
    R = V @ D @ Ut
    return R, mu_t - (R @ mu_s[..., None])[..., 0]


def near_band(points: np.ndarray, half_width: float) -> np.ndarray:
    """The points whose depth lies within ``half_width`` of the median: the object, not the table
    behind it or an occluder in front."""
    if len(points) == 0:
        return points
    median = np.median(points[:, 2])
    return points[np.abs(points[:, 2] - median) <= half_width]


@dataclass(frozen=True)
class DepthTask:
    """One object's input to the depth stage: the network's pose, its box in the depth image's
    pixels (x1 y1 x2 y2, pixel edges), its model, its label mask (H x W bool, or None) and the
    rotations ICP starts from besides the network's."""

    rotation: np.ndarray  # 3 x 3 object -> camera
    translation: np.ndarray  # (3,)
    box: np.ndarray
    model: ObjectModel
    mask: np.ndarray | None = None
    starts: Sequence[np.ndarray] = ()


def refine_with_depth(rotation: np.ndarray, translation: np.ndarray, box: np.ndarray, depth: np.ndarray,
                      K: np.ndarray, model: ObjectModel, mask: np.ndarray | None,
                      config: DepthConfig, starts: Sequence[np.ndarray] = ()) -> DepthResult:
    """The pose of one object after the depth stage (``refine_objects`` for one object)."""
    return refine_objects([DepthTask(rotation, translation, box, model, mask, tuple(starts))], depth, K, config)[0]


@dataclass
class _Fitting:
    """An object that passed the depth checks, on its way through ICP."""

    index: int  # in the caller's tasks
    rotation: np.ndarray  # the network's
    start: np.ndarray  # the rotation ICP refines from
    t: np.ndarray  # the depth-measured translation, then the screened fit's
    points: np.ndarray  # (n, 3) its depth points, camera frame
    model: ObjectModel
    candidates: list[np.ndarray]  # the network's rotation and the task's starts


def refine_objects(tasks: Sequence[DepthTask], depth: np.ndarray, K: np.ndarray,
                   config: DepthConfig) -> list[DepthResult]:
    """The poses of a frame's objects after the depth stage (see the module docstring), in the
    order of ``tasks``. ICP starts from the network's rotation and from each of the task's
    ``starts`` (the track's last refined rotation, rotations spread over SO(3)); with several,
    they are screened on a subset of the points and the best is refined on all. The fit with the
    smallest truncated residual wins; near-ties (``config.tie``) go to the fit nearest the
    network's rotation. ``config.max_ms`` bounds ICP at that many milliseconds per object, for
    all objects together (they are refined in one loop)."""
    results: list[DepthResult | None] = []
    fitting: list[_Fitting] = []
    for index, task in enumerate(tasks):
        rotation = np.asarray(task.rotation, dtype=np.float64)
        translation = np.asarray(task.translation, dtype=np.float64)
        model = task.model
        points, _ = object_points(depth, K, task.box, task.mask, config)
        points = near_band(points, config.band * model.half_extent)
        if len(points) < config.min_pixels:
            results.append(DepthResult(rotation, translation, False, "too few depth pixels", len(points)))
            continue
        if translation[2] <= 1e-6 or not np.all(np.isfinite(translation)):
            results.append(DepthResult(rotation, translation, False, "behind the camera", len(points)))
            continue
        depth_z = float(np.median(points[:, 2])) + model.half_extent
        if config.ray == "points":  # the visible surface's median direction: lateral error from the depth image
            ray = np.median(points[:, :2] / points[:, 2:], axis=0)
            t = np.array([ray[0] * depth_z, ray[1] * depth_z, depth_z])
        else:  # the network's ray, the measured depth
            t = translation * (depth_z / translation[2])
        if config.icp == "none":
            results.append(DepthResult(rotation, t, True, "", len(points)))
            continue
        results.append(None)
        candidates = [rotation, *(np.asarray(R0, dtype=np.float64) for R0 in task.starts)]
        fitting.append(_Fitting(index, rotation, rotation, t, points, model, candidates))
    screening = [f for f in fitting if len(f.candidates) > 1]
    if screening:  # screen the starts cheaply on a subset of the points, refine the best
        subsets = [f.points[np.linspace(0, len(f.points) - 1, min(len(f.points), 150)).astype(int)] for f in screening]
        screened = _screen([np.stack(f.candidates) for f in screening], [f.t for f in screening], subsets,
                           [f.model for f in screening], config)
        for f, fits in zip(screening, screened, strict=True):
            f.start, f.t = _closest_good_fit(fits, f.rotation, config.tie)[:2]
    if fitting:
        R, t, rms = _icp(np.stack([f.start for f in fitting]), np.stack([f.t for f in fitting]),
                         [f.points for f in fitting], [f.model for f in fitting], config)
        for k, f in enumerate(fitting):
            results[f.index] = DepthResult(R[k], t[k], True, "", len(f.points), float(rms[k]))
    return [result for result in results if result is not None]


def _padded(point_sets: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Point sets of different sizes as one (O, n, 3) array (zeros after each set's end) and the
    mask (O, n) of real points."""
    size = max(len(p) for p in point_sets)
    points = np.zeros((len(point_sets), size, 3))
    real = np.zeros((len(point_sets), size), dtype=bool)
    for o, p in enumerate(point_sets):
        points[o, : len(p)], real[o, : len(p)] = p, True
    return points, real


def _distances(local: np.ndarray, matched: np.ndarray, upper: float) -> np.ndarray:
    """Row-wise distances between points (n, 3) and their matches, infinite beyond ``upper``."""
    offset = local - matched
    distance = np.sqrt((offset * offset).sum(axis=1))
    distance[distance > upper] = np.inf
    return distance


def _nearest(models: list[ObjectModel], owner: np.ndarray, local: np.ndarray,
             radius: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For fits (F, n, 3) of object-frame points, each fit of object ``owner[f]``: the distance
    (F, n; infinite beyond that object's ``radius``) to the nearest model point, and that point."""
    fits, size, _ = local.shape
    distance, matched = np.empty((fits, size)), np.empty((fits, size, 3))
    for o, model in enumerate(models):
        rows = np.flatnonzero(owner == o)
        if len(rows):
            points = local[rows].reshape(-1, 3)
            found = model.points[model.closest.nearest(points)]
            distance[rows] = _distances(points, found, float(radius[o])).reshape(len(rows), size)
            matched[rows] = found.reshape(len(rows), size, 3)
    return distance, matched


def _match_schedule(models: list[ObjectModel], config: DepthConfig) -> tuple[np.ndarray, int]:
    """Where ICP starts (screening and refining alike): each object's first match radius (its
    size, halved each step down to ``inlier_m``) and the inliers a fit needs."""
    radius = np.array([max(4.0 * m.half_extent, 2.0 * config.inlier_m) for m in models])
    return radius, max(config.min_pixels // 2, 6)


def _screen(starts: list[np.ndarray], t: list[np.ndarray], points: list[np.ndarray], models: list[ObjectModel],
            config: DepthConfig, iterations: int = 5) -> list[list[tuple[np.ndarray, np.ndarray, float, float]]]:
    """For each object o: ICP from every rotation of ``starts[o]`` (S, 3, 3) and ``t[o]``,
    ``iterations`` steps each, on ``points[o]``, as fits (R, t, nan, truncated residual). All
    objects' starts step together: one batched SVD per step. A start whose inliers fall below what
    a fit needs stops there (its radius only shrinks, so it would not recover)."""
    P, real = _padded(points)
    owner = np.concatenate([np.full(len(s), o) for o, s in enumerate(starts)])
    R = np.concatenate(starts)
    T = np.stack([t[o] for o in owner])
    radius, enough = _match_schedule(models, config)
    observed, own_real = P[owner], real[owner]
    for _ in range(iterations):
        local = (observed - T[:, None]) @ R  # R^T (p - t) per fit, point by point
        distance, matched = _nearest(models, owner, local, radius)
        inlier = np.isfinite(distance) & own_real
        live = inlier.sum(axis=1) >= enough
        if not live.any():
            break
        R_new, T_new = weighted_kabsch(matched, observed, inlier.astype(np.float64))
        R[live], T[live] = R_new[live], T_new[live]
        radius = np.maximum(config.inlier_m, 0.5 * radius)
    local = (observed - T[:, None]) @ R
    distance, _ = _nearest(models, owner, local, np.full(len(models), np.inf))
    truncated = (np.minimum(distance, config.inlier_m) ** 2 * own_real).sum(axis=1) / own_real.sum(axis=1)
    fits: list[list[tuple[np.ndarray, np.ndarray, float, float]]] = [[] for _ in models]
    for f, o in enumerate(owner):
        fits[o].append((R[f], T[f], float("nan"), float(truncated[f])))
    return fits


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


def _icp(R: np.ndarray, t: np.ndarray, points: list[np.ndarray], models: list[ObjectModel],
         config: DepthConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Point-to-point ICP of each object's observed ``points[o]`` (camera frame) onto its model,
    from R[o] (O, 3, 3) and t[o] (O, 3), all objects in one loop: each point is matched to its
    nearest model point (in the object frame), the pose refitted. The match radius starts at the
    object's size and shrinks to ``inlier_m``; an object stops at the iteration count, at
    convergence or with too few inliers, all of them at the time bound (``max_ms`` per object).
    Returns the poses and each object's inlier RMS (nan where no step was taken)."""
    count = len(models)
    bound = config.max_ms / 1000.0 * count if config.max_ms is not None else float("inf")
    deadline = time.perf_counter() + bound
    P, real = _padded(points)
    R, t = R.copy(), t.copy()
    radius, enough = _match_schedule(models, config)
    rms = np.full(count, np.nan)
    active = np.arange(count)  # the objects still refining
    for _ in range(config.icp_iterations):
        observed, Ra, ta = P[active], R[active], t[active]
        local = (observed - ta[:, None]) @ Ra  # R^T (p - t), point by point
        distance, matched = _nearest(models, active, local, radius)
        inlier = np.isfinite(distance) & real[active]
        inliers = inlier.sum(axis=1)
        enough_here = inliers >= enough
        if not enough_here.any():
            break
        rms[active[enough_here]] = np.sqrt((np.where(inlier, distance, 0.0) ** 2).sum(axis=1)[enough_here]
                                           / inliers[enough_here])
        weight = inlier.astype(np.float64)
        if config.icp_rotation:
            R_new, t_new = weighted_kabsch(matched, observed, weight)
        else:  # the mean offset of the inliers from their rotated model points
            offset = (observed - matched @ np.swapaxes(Ra, 1, 2)) * weight[..., None]
            R_new, t_new = Ra, offset.sum(axis=1) / np.maximum(inliers, 1)[:, None]
        step = np.linalg.norm(t_new - ta, axis=1)
        moved = active[enough_here]
        R[moved], t[moved] = R_new[enough_here], t_new[enough_here]
        radius = np.maximum(config.inlier_m, 0.5 * radius)
        active = active[enough_here & (step >= 1e-4)]
        if len(active) == 0 or time.perf_counter() > deadline:
            break
    return R, t, rms
