"""Rigid-body geometry shared by the model, the data tools and the metrics.

Every function works on numpy arrays and on torch tensors alike (batched over leading
dimensions) and returns the same kind it was given, so training code and offline tools use one
implementation.

Conventions (see DESIGN.md):
- quaternions are (w, x, y, z), unit norm, returned with w >= 0;
- poses are 4x4 homogeneous matrices, object->camera for objects, world->camera for cameras;
- pixel coordinates are (u, v) = (column, row), with K = [[fx, 0, px], [0, fy, py], [0, 0, 1]].
"""

from __future__ import annotations

from types import ModuleType
from typing import Any

import numpy as np

Array = Any  # numpy.ndarray or torch.Tensor


def _xp(x: Array) -> ModuleType:
    """The array namespace of ``x``: torch for tensors, numpy otherwise (torch imported lazily)."""
    if type(x).__module__.startswith("torch"):
        import torch

        return torch
    return np


def _asarray(x: Array) -> Array:
    return x if _xp(x) is not np else np.asarray(x, dtype=np.float64)


def quat_to_matrix(q: Array) -> Array:
    """Rotation matrices (..., 3, 3) from quaternions (..., 4) in (w, x, y, z); q is normalised first."""
    q = _asarray(q)
    xp = _xp(q)
    q = q / xp.sqrt((q * q).sum(-1, keepdims=True))
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    rows = [
        1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
        2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
        2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
    ]
    return xp.stack(rows, -1).reshape((*q.shape[:-1], 3, 3))


def matrix_to_quat(R: Array) -> Array:
    """Quaternions (..., 4) in (w, x, y, z) with w >= 0 from rotation matrices (..., 3, 3).

    Shepperd's method: of the four algebraically equivalent formulas, each matrix uses the one
    with the largest denominator, which keeps the result accurate for every rotation.
    """
    R = _asarray(R)
    xp = _xp(R)
    r00, r11, r22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    r01, r02, r10, r12, r20, r21 = R[..., 0, 1], R[..., 0, 2], R[..., 1, 0], R[..., 1, 2], R[..., 2, 0], R[..., 2, 1]
    trace = r00 + r11 + r22
    cands = xp.stack(
        [
            xp.stack([1 + trace, r21 - r12, r02 - r20, r10 - r01], -1),
            xp.stack([r21 - r12, 1 + r00 - r11 - r22, r01 + r10, r02 + r20], -1),
            xp.stack([r02 - r20, r01 + r10, 1 - r00 + r11 - r22, r12 + r21], -1),
            xp.stack([r10 - r01, r02 + r20, r12 + r21, 1 - r00 - r11 + r22], -1),
        ],
        -2,
    )
    choice = xp.argmax(xp.stack([trace, r00, r11, r22], -1), -1)
    slots = xp.arange(4) if xp is np else xp.arange(4, device=R.device)
    pick = choice[..., None] == slots
    q = xp.where(pick[..., None], cands, 0 * cands).sum(-2)
    q = q / xp.sqrt((q * q).sum(-1, keepdims=True))
    return xp.where(q[..., :1] < 0, -q, q)


def quat_multiply(a: Array, b: Array) -> Array:
    """Hamilton product a * b of (w, x, y, z) quaternions: rotating by b, then by a."""
    a, b = _asarray(a), _asarray(b)
    xp = _xp(a)
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return xp.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        -1,
    )


def make_pose(R: Array, t: Array) -> Array:
    """4x4 homogeneous matrices (..., 4, 4) from rotations (..., 3, 3) and translations (..., 3)."""
    R, t = _asarray(R), _asarray(t)
    xp = _xp(R)
    top = xp.concatenate([R, t[..., :, None]], -1)
    bottom = xp.zeros_like(top[..., :1, :])
    bottom[..., 0, 3] = 1
    return xp.concatenate([top, bottom], -2)


def invert_pose(T: Array) -> Array:
    """Inverse of rigid transforms (..., 4, 4): [R | t]^-1 = [R^T | -R^T t]."""
    T = _asarray(T)
    R_inv = T[..., :3, :3].mT
    return make_pose(R_inv, -(R_inv @ T[..., :3, 3:])[..., 0])


def compose(*poses: Array) -> Array:
    """Product of rigid transforms, left to right: compose(A, B) maps x to A @ B @ x."""
    result = _asarray(poses[0])
    for pose in poses[1:]:
        result = result @ _asarray(pose)
    return result


def relative_motion(world_to_cam_a: Array, world_to_cam_b: Array) -> Array:
    """Camera motion T_b<-a that maps points in camera a's frame into camera b's: RT_b @ RT_a^-1."""
    return compose(world_to_cam_b, invert_pose(world_to_cam_a))


def transform_points(T: Array, points: Array) -> Array:
    """Apply rigid transforms (..., 4, 4) to points (..., N, 3)."""
    T, points = _asarray(T), _asarray(points)
    return points @ T[..., :3, :3].mT + T[..., None, :3, 3]


def project(points: Array, K: Array) -> Array:
    """Pixel coordinates (..., N, 2) of camera-frame points (..., N, 3) under intrinsics (..., 3, 3)."""
    points, K = _asarray(points), _asarray(K)
    fx, fy = K[..., 0, 0, None], K[..., 1, 1, None]
    px, py = K[..., 0, 2, None], K[..., 1, 2, None]
    z = points[..., 2]
    xp = _xp(points)
    return xp.stack([fx * points[..., 0] / z + px, fy * points[..., 1] / z + py], -1)


def backproject(uv: Array, depth: Array, K: Array) -> Array:
    """Camera-frame points (..., N, 3) from pixels (..., N, 2) and their depths (..., N) (z, metres)."""
    uv, depth, K = _asarray(uv), _asarray(depth), _asarray(K)
    fx, fy = K[..., 0, 0, None], K[..., 1, 1, None]
    px, py = K[..., 0, 2, None], K[..., 1, 2, None]
    xp = _xp(uv)
    return xp.stack([(uv[..., 0] - px) / fx * depth, (uv[..., 1] - py) / fy * depth, depth], -1)


def translation_from_center(center: Array, tz: Array, K: Array) -> Array:
    """Translations (..., 3) from the object-centre pixel (..., 2), its depth Tz (...) and K (..., 3, 3).

    Inverts c = (fx Tx/Tz + px, fy Ty/Tz + py), the PoseCNN / VideoPose parametrisation; the model
    predicts c as the ROI centre plus an offset (Δcx, Δcy).
    """
    return backproject(_asarray(center)[..., None, :], _asarray(tz)[..., None], K)[..., 0, :]


def center_from_translation(t: Array, K: Array) -> tuple[Array, Array]:
    """The object-centre pixel (..., 2) and depth Tz (...) of translations (..., 3): the inverse of above."""
    t = _asarray(t)
    return project(t[..., None, :], K)[..., 0, :], t[..., 2]


def ray_rotation(center: Array, K: Array) -> Array:
    """Quaternions (..., 4), (w, x, y, z), of the smallest rotation taking the optical axis +z onto
    the viewing ray through pixel ``center`` (..., 2).

    An allocentric rotation (the object's rotation as seen along its own viewing ray) becomes
    the camera-frame one as ``quat_multiply(ray_rotation(c, K), q_allo)``: a crop looks the same
    wherever it lies in the image, so the network regresses the allocentric form.
    """
    ray = backproject(_asarray(center)[..., None, :], _asarray(center)[..., :1] * 0 + 1, K)[..., 0, :]
    xp = _xp(ray)
    ray = ray / xp.sqrt((ray * ray).sum(-1, keepdims=True))
    # q = normalise(1 + z.r, z x r) with z = (0, 0, 1): z x r = (-r_y, r_x, 0); r_z > 0 in front.
    q = xp.stack([1 + ray[..., 2], -ray[..., 1], ray[..., 0], 0 * ray[..., 0]], -1)
    return q / xp.sqrt((q * q).sum(-1, keepdims=True))


def scale_intrinsics(K: Array, sx: float, sy: float) -> Array:
    """Intrinsics (..., 3, 3) after resizing the image by (sx, sy), pixel centres kept aligned:
    u' = (u + 0.5) * sx - 0.5. Pixel coordinates (boxes included) map with ``scale_pixels``."""
    K = _asarray(K)
    out = K * 1.0
    out[..., 0, 0] = K[..., 0, 0] * sx
    out[..., 1, 1] = K[..., 1, 1] * sy
    out[..., 0, 2] = (K[..., 0, 2] + 0.5) * sx - 0.5
    out[..., 1, 2] = (K[..., 1, 2] + 0.5) * sy - 0.5
    return out


def scale_pixels(uv: Array, sx: float, sy: float) -> Array:
    """Pixel coordinates (..., 2k) as (u, v, u, v, ...) after resizing the image by (sx, sy)."""
    uv = _asarray(uv)
    xp = _xp(uv)
    scale = xp.asarray([sx, sy] * (uv.shape[-1] // 2), dtype=uv.dtype)
    return (uv + 0.5) * scale - 0.5


def grow_boxes(boxes: np.ndarray, fraction: float) -> np.ndarray:
    """Boxes (..., 4 x1 y1 x2 y2) with ``fraction`` of their width and height added, half on each
    side (the centre kept)."""
    boxes = np.asarray(boxes, dtype=np.float64)
    half = 0.5 * fraction * (boxes[..., 2:] - boxes[..., :2])
    return np.concatenate([boxes[..., :2] - half, boxes[..., 2:] + half], axis=-1)


def look_at(eye: Array, target: Array, up: Array = (0.0, 0.0, 1.0)) -> np.ndarray:
    """World->camera pose of an optical-frame camera (x right, y down, z forward) at ``eye`` facing ``target``."""
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    z_axis = target - eye
    z_axis /= np.linalg.norm(z_axis)
    x_axis = np.cross(z_axis, up)
    x_axis /= np.linalg.norm(x_axis)
    y_axis = np.cross(z_axis, x_axis)
    cam_to_world = make_pose(np.stack([x_axis, y_axis, z_axis], axis=1), eye)
    return invert_pose(cam_to_world)


def rotation_about_axis(axis: Array, angle: float) -> np.ndarray:
    """3x3 rotation by ``angle`` radians about ``axis`` (Rodrigues' formula)."""
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    skew = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * skew + (1 - np.cos(angle)) * skew @ skew
