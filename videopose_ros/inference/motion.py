"""The camera pose at an image's stamp from a short buffer of odometry samples: linear
interpolation of the camera position and SLERP of its orientation between the two samples that
bracket the stamp. Outside the buffer (beyond a small tolerance) or across a gap in the samples
there is no answer, so that a stale or missing odometry never passes for a real one."""

from __future__ import annotations

import bisect
from collections import deque

import numpy as np
from scipy.spatial.transform import Rotation, Slerp


class PoseBuffer:
    def __init__(self, horizon_s: float = 2.0, max_interval_s: float = 0.5, tolerance_s: float = 0.02) -> None:
        self.horizon_s, self.max_interval_s, self.tolerance_s = horizon_s, max_interval_s, tolerance_s
        self._stamps: deque[float] = deque()
        self._poses: deque[np.ndarray] = deque()  # camera -> world

    def __len__(self) -> int:
        return len(self._stamps)

    def newest(self) -> float:
        """Stamp of the newest sample (-inf when empty)."""
        return self._stamps[-1] if self._stamps else float("-inf")

    def clear(self) -> None:
        self._stamps.clear()
        self._poses.clear()

    def add(self, stamp: float, world_to_camera: np.ndarray) -> None:
        """A sample; one older than the newest restarts the buffer (a bag loop, a clock reset)."""
        if not np.all(np.isfinite(world_to_camera)):
            raise ValueError("odometry pose is not finite")
        if self._stamps and stamp < self._stamps[-1]:
            self.clear()
        T = np.asarray(world_to_camera, dtype=np.float64)
        camera_to_world = np.eye(4)
        camera_to_world[:3, :3], camera_to_world[:3, 3] = T[:3, :3].T, -T[:3, :3].T @ T[:3, 3]
        self._stamps.append(float(stamp))
        self._poses.append(camera_to_world)
        while self._stamps and self._stamps[-1] - self._stamps[0] > self.horizon_s:
            self._stamps.popleft()
            self._poses.popleft()

    def at(self, stamp: float) -> np.ndarray | None:
        """World -> camera at ``stamp``, or None when the buffer does not cover it."""
        if not self._stamps:
            return None
        stamps = list(self._stamps)
        i = bisect.bisect_left(stamps, stamp)
        if i < len(stamps) and abs(stamps[i] - stamp) <= 1e-9:
            pose = self._poses[i]
        elif i == 0 or i == len(stamps):
            nearest = 0 if i == 0 else len(stamps) - 1
            if abs(stamps[nearest] - stamp) > self.tolerance_s:
                return None
            pose = self._poses[nearest]
        else:
            t0, t1 = stamps[i - 1], stamps[i]
            if t1 - t0 > self.max_interval_s:
                return None
            a, b = self._poses[i - 1], self._poses[i]
            w = (stamp - t0) / (t1 - t0)
            rotation = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([a[:3, :3], b[:3, :3]])))([w]).as_matrix()[0]
            pose = np.eye(4)
            pose[:3, :3], pose[:3, 3] = rotation, (1 - w) * a[:3, 3] + w * b[:3, 3]
        out = np.eye(4)
        out[:3, :3], out[:3, 3] = pose[:3, :3].T, -pose[:3, :3].T @ pose[:3, 3]
        return out
