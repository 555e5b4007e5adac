"""World-frame track fusion: a static object seen along different rays converges below the
single-frame error, an outlier is ignored, outliers in a row restart the track, and whatever
comes in (generated sequences) leaves the fused pose finite with an SPD covariance."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from videopose_ros.geometry import look_at
from videopose_ros.inference.frames import FusionConfig
from videopose_ros.inference.fusion import TrackFusion, pose_covariance, ray_covariance

OBJECT_IN_WORLD = np.array([0.1, -0.05, 0.0])


def _camera(angle: float) -> np.ndarray:
    """World -> camera of a camera 0.8 m from the object, ``angle`` radians around it."""
    eye = OBJECT_IN_WORLD + np.array([0.8 * np.cos(angle), 0.8 * np.sin(angle), 0.5])
    return look_at(eye, OBJECT_IN_WORLD)


def _estimate(world_to_camera: np.ndarray, error_along_ray: float) -> np.ndarray:
    """The object's pose in the camera, its position pushed ``error_along_ray`` metres along the ray."""
    pose = np.eye(4)
    centre = world_to_camera[:3, :3] @ OBJECT_IN_WORLD + world_to_camera[:3, 3]
    pose[:3, 3] = centre * (1.0 + error_along_ray / np.linalg.norm(centre))
    return pose


def test_ray_covariance_is_long_on_the_ray_and_narrow_across_it() -> None:
    t = np.array([0.3, -0.2, 0.9])
    cov = ray_covariance(t, along=0.1, lateral=0.01)
    ray = t / np.linalg.norm(t)
    np.testing.assert_allclose(cov @ ray, 0.01 * ray, atol=1e-12)
    across = np.cross(ray, [0.0, 0.0, 1.0])
    across /= np.linalg.norm(across)
    np.testing.assert_allclose(cov @ across, 1e-4 * across, atol=1e-12)


def test_views_from_other_directions_shrink_the_error_along_each_ray() -> None:
    """Errors of 10 cm (sigma) along the ray, over 40 views sweeping 90 degrees around the object:
    the fused position is a few cm off at most, against about 8 cm for a single frame."""
    rng = np.random.default_rng(0)
    fusion = TrackFusion()
    single, fused = [], []
    for angle in np.linspace(0.0, np.pi / 2, 40):
        camera = _camera(angle)
        estimate = _estimate(camera, rng.normal(0.0, 0.1))
        covariance = pose_covariance(ray_covariance(estimate[:3, 3], 0.1, 0.005), 0.5)
        outcome = fusion.update(1, estimate, covariance, camera)
        truth = camera[:3, :3] @ OBJECT_IN_WORLD + camera[:3, 3]
        single.append(np.linalg.norm(estimate[:3, 3] - truth))
        fused.append(np.linalg.norm(outcome.pose[:3, 3] - truth))
    assert np.median(single) > 0.05
    assert np.mean(fused[-10:]) < 0.03, fused[-10:]
    # the fused covariance shrinks below one frame's along the current ray
    ray = outcome.pose[:3, 3] / np.linalg.norm(outcome.pose[:3, 3])
    assert ray @ outcome.covariance[:3, :3] @ ray < 0.1 * 0.1**2


def test_one_outlier_is_ignored_and_outliers_in_a_row_restart_the_track() -> None:
    config = FusionConfig(max_outliers=3)
    fusion = TrackFusion(config)
    camera = _camera(0.3)
    covariance = pose_covariance(ray_covariance(np.array([0.0, 0.0, 1.0]), 0.01, 0.005), 0.2)
    for _ in range(5):
        fusion.update(7, _estimate(camera, 0.0), covariance, camera)
    moved = _estimate(camera, 0.0)
    moved[:3, 3] += np.array([0.2, 0.0, 0.0])  # pushed 20 cm sideways
    first = fusion.update(7, moved, covariance, camera)
    assert first.outlier and not first.restarted
    np.testing.assert_allclose(first.pose[:3, 3], _estimate(camera, 0.0)[:3, 3], atol=1e-3)  # still the old place
    fusion.update(7, moved, covariance, camera)
    third = fusion.update(7, moved, covariance, camera)
    assert third.restarted
    np.testing.assert_allclose(third.pose[:3, 3], moved[:3, 3], atol=1e-9)


def test_rotation_is_fused_on_the_tangent_space() -> None:
    """Rotations scattered 10 degrees about a true one fuse to within 3 degrees of it."""
    truth = Rotation.from_euler("xyz", [20, -35, 60], degrees=True)
    rng = np.random.default_rng(2)
    fusion = TrackFusion()
    camera = np.eye(4)
    for _ in range(40):
        estimate = np.eye(4)
        estimate[:3, :3] = (Rotation.from_rotvec(rng.normal(0.0, np.radians(10), 3)) * truth).as_matrix()
        estimate[:3, 3] = [0.0, 0.0, 1.0]
        outcome = fusion.update(3, estimate, pose_covariance(0.0001 * np.eye(3), np.radians(10)), camera)
    error = (Rotation.from_matrix(outcome.pose[:3, :3]) * truth.inv()).magnitude()
    assert np.degrees(error) < 3.0


finite = st.floats(-1e3, 1e3, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(arrays(np.float64, 3, elements=finite), arrays(np.float64, 3, elements=st.floats(-4, 4)),
                          arrays(np.float64, 3, elements=st.floats(-4, 4)), arrays(np.float64, 3, elements=finite),
                          st.floats(1e-4, 10.0), st.floats(1e-4, 10.0), st.floats(1e-3, 3.0), st.integers(1, 3)),
                min_size=1, max_size=25))
def test_any_sequence_leaves_the_fused_pose_finite_and_its_covariance_spd(steps: list) -> None:
    fusion = TrackFusion()
    for position, object_turn, camera_turn, camera_position, along, lateral, rotation_sigma, track in steps:
        estimate = np.eye(4)
        estimate[:3, :3] = Rotation.from_rotvec(object_turn).as_matrix()
        estimate[:3, 3] = position
        camera = np.eye(4)
        camera[:3, :3] = Rotation.from_rotvec(camera_turn).as_matrix()
        camera[:3, 3] = camera_position
        covariance = pose_covariance(ray_covariance(position, along, lateral), rotation_sigma)
        outcome = fusion.update(track, estimate, covariance, camera)
        assert np.all(np.isfinite(outcome.pose)) and np.all(np.isfinite(outcome.covariance))
        np.testing.assert_allclose(outcome.pose[:3, :3] @ outcome.pose[:3, :3].T, np.eye(3), atol=1e-6)
        np.testing.assert_allclose(outcome.covariance, outcome.covariance.T, atol=1e-12)
        assert np.linalg.eigvalsh(outcome.covariance).min() > 0
