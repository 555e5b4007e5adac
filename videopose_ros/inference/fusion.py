"""World-frame fusion of each track, for objects that stand still while the camera moves.

Each frame's estimate (object -> camera, with its 6 x 6 covariance in the camera frame) is carried
into the world frame with the camera pose and fused into the track's state by a recursive
estimator on SE(3): translation and rotation are kept apart (a Kalman filter on the position,
and one on the rotation's tangent space, the innovation ``log(R_meas R_fused^T)`` about world
axes), each with a small random walk per frame. A network's translation error lies along its
viewing ray; views from other directions shrink the fused covariance across it.

Gating: an estimate whose translation lies beyond ``gate_chi2`` (squared Mahalanobis distance of
the innovation) is an outlier and not fused; ``max_outliers`` in a row mean the object was moved
or the track was wrong, and the track starts over from the newest estimate. A rotation beyond
``gate_chi2`` is not fused. A rotation refined by ICP against the depth image errs by another
mode (a flipped fit), not by noise to average: one further than ``rotation_gate_deg`` from the
fused one is not fused, and ``max_outliers`` such in a row re-start the rotation alone from the
newest (a wrong first fit, an object turned in place); the position is kept. The network's own
rotations scatter about the truth with long tails: averaging them all scores higher than gating
them (docs/results/fusion_rotation/).

The fused pose is returned in the current camera frame, with its covariance rotated there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from videopose_ros.inference.frames import FusionConfig


def ray_covariance(translation: np.ndarray, along: float, lateral: float) -> np.ndarray:
    """3 x 3 covariance with standard deviation ``along`` on the viewing ray through
    ``translation`` and ``lateral`` across it."""
    ray = np.asarray(translation, dtype=np.float64)
    norm = np.linalg.norm(ray)
    ray = ray / norm if norm > 1e-9 else np.array([0.0, 0.0, 1.0])
    outer = np.outer(ray, ray)
    return along**2 * outer + lateral**2 * (np.eye(3) - outer)


def pose_covariance(translation_cov: np.ndarray, rotation_sigma: float) -> np.ndarray:
    """The 6 x 6 block-diagonal covariance (x y z, then rotation about x y z)."""
    out = np.zeros((6, 6))
    out[:3, :3] = translation_cov
    out[3:, 3:] = rotation_sigma**2 * np.eye(3)
    return out


def _symmetric(matrix: np.ndarray) -> np.ndarray:
    return 0.5 * (matrix + matrix.T)


@dataclass
class FusedTrack:
    position: np.ndarray  # (3,) object centre in the world
    position_cov: np.ndarray  # 3 x 3
    rotation: np.ndarray  # 3 x 3 object -> world
    rotation_cov: np.ndarray  # 3 x 3 about world axes
    outliers: int = 0  # gated translations in a row
    rotation_outliers: int = 0  # gated rotations in a row (their translations fused)
    fused: int = 1  # estimates fused since the track (re)started


@dataclass(frozen=True)
class FusionOutcome:
    pose: np.ndarray  # 4 x 4 object -> camera, fused
    covariance: np.ndarray  # 6 x 6 camera frame
    outlier: bool  # this frame's translation was gated out
    restarted: bool  # this frame restarted the track


class TrackFusion:
    """Fused states by track id."""

    def __init__(self, config: FusionConfig = FusionConfig()) -> None:
        self.config = config
        self.tracks: dict[int, FusedTrack] = {}

    def reset(self) -> None:
        self.tracks.clear()

    def keep(self, track_ids: set[int]) -> None:
        """Forget the tracks not in ``track_ids`` (those the engine dropped)."""
        for track_id in set(self.tracks) - track_ids:
            del self.tracks[track_id]

    def predict(self, track_id: int, world_to_camera: np.ndarray) -> np.ndarray | None:
        """The track's fused pose (4 x 4 object -> camera) seen from ``world_to_camera``; None for
        a track with no fused state."""
        track = self.tracks.get(track_id)
        if track is None:
            return None
        pose = np.eye(4)
        pose[:3, :3] = world_to_camera[:3, :3] @ track.rotation
        pose[:3, 3] = world_to_camera[:3, :3] @ track.position + world_to_camera[:3, 3]
        return pose

    def update(self, track_id: int, object_to_camera: np.ndarray, covariance: np.ndarray,
               world_to_camera: np.ndarray, refined: bool = False) -> FusionOutcome:
        """Fuse one estimate (4 x 4 object -> camera, 6 x 6 camera-frame covariance) of track
        ``track_id`` seen from a camera at ``world_to_camera``; ``refined``: its rotation came from
        ICP against the depth image (gated by angle)."""
        cam_to_world = np.linalg.inv(world_to_camera)
        R_wc = cam_to_world[:3, :3]
        position = R_wc @ object_to_camera[:3, 3] + cam_to_world[:3, 3]
        rotation = R_wc @ object_to_camera[:3, :3]
        position_cov = _symmetric(R_wc @ covariance[:3, :3] @ R_wc.T)
        rotation_cov = _symmetric(R_wc @ covariance[3:, 3:] @ R_wc.T)
        track = self.tracks.get(track_id)
        outlier = restarted = False
        if track is None:
            track = self.tracks[track_id] = FusedTrack(position, position_cov, rotation, rotation_cov)
        else:
            cfg = self.config
            track.position_cov = track.position_cov + cfg.process_translation_m**2 * np.eye(3)
            track.rotation_cov = track.rotation_cov + cfg.process_rotation_rad**2 * np.eye(3)
            innovation = position - track.position
            S = track.position_cov + position_cov
            if innovation @ np.linalg.solve(S, innovation) > cfg.gate_chi2:
                outlier = True
                track.outliers += 1
                if track.outliers >= cfg.max_outliers:
                    restarted = True
                    track = self.tracks[track_id] = FusedTrack(position, position_cov, rotation, rotation_cov)
            else:
                track.outliers = 0
                track.position, track.position_cov = _kalman(track.position, track.position_cov, innovation,
                                                             position_cov)
                self._fuse_rotation(track, rotation, rotation_cov, refined)
                track.fused += 1
        pose = self.predict(track_id, world_to_camera)
        R_cw = world_to_camera[:3, :3]
        out_cov = np.zeros((6, 6))
        out_cov[:3, :3] = _symmetric(R_cw @ track.position_cov @ R_cw.T)
        out_cov[3:, 3:] = _symmetric(R_cw @ track.rotation_cov @ R_cw.T)
        return FusionOutcome(pose, out_cov, outlier, restarted)

    def _fuse_rotation(self, track: FusedTrack, rotation: np.ndarray, rotation_cov: np.ndarray,
                       refined: bool) -> None:
        """Fuse one world-frame rotation into ``track``, or gate it; a refined one gated
        ``max_outliers`` times in a row re-starts the rotation."""
        cfg = self.config
        delta = Rotation.from_matrix(rotation @ track.rotation.T).as_rotvec()
        S_r = track.rotation_cov + rotation_cov
        within = not refined or np.linalg.norm(delta) <= np.radians(cfg.rotation_gate_deg)
        if within and delta @ np.linalg.solve(S_r, delta) <= cfg.gate_chi2:
            track.rotation_outliers = 0
            correction, track.rotation_cov = _kalman(np.zeros(3), track.rotation_cov, delta, rotation_cov)
            track.rotation = Rotation.from_rotvec(correction).as_matrix() @ track.rotation
            return
        if not refined:
            return
        track.rotation_outliers += 1
        if track.rotation_outliers >= cfg.max_outliers:
            track.rotation, track.rotation_cov, track.rotation_outliers = rotation, rotation_cov, 0


def _kalman(state: np.ndarray, cov: np.ndarray, innovation: np.ndarray,
            measurement_cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One Kalman update with an identity measurement model; Joseph form, so the covariance stays
    symmetric positive definite."""
    gain = np.linalg.solve((cov + measurement_cov).T, cov.T).T  # cov (cov + R)^-1
    keep = np.eye(len(state)) - gain
    new_cov = keep @ cov @ keep.T + gain @ measurement_cov @ gain.T
    return state + gain @ innovation, _symmetric(new_cov)
