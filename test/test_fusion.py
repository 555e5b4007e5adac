"""World-frame track fusion: a static object seen along different rays converges below the
single-frame error, an outlier is ignored, outliers in a row restart the track, a depth-refined
rotation of another mode is not averaged in and such rotations in a row re-start the rotation,
and whatever comes in (generated sequences) leaves the fused pose finite with an SPD covariance."""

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


def _rotation_error_deg(pose: np.ndarray, truth: Rotation) -> float:
    return float(np.degrees((Rotation.from_matrix(pose[:3, :3]) * truth.inv()).magnitude()))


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
    assert _rotation_error_deg(outcome.pose, truth) < 3.0


def _posed(rotation: Rotation) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = rotation.as_matrix(), [0.05, -0.02, 0.9]
    return pose


ROTATION_COV = pose_covariance(0.0001 * np.eye(3), 0.5)  # the engine's sigma for a depth-refined rotation


def test_a_refined_rotation_far_from_the_fused_one_is_not_averaged_in() -> None:
    """One depth-refined estimate 60 degrees off (a flipped fit) leaves the fused rotation where it
    was, although the rotation covariance (0.5 rad) lets the chi-square gate pass it; the network's
    own rotation as far off is averaged in, as the chi-square gate says."""
    truth = Rotation.from_euler("xyz", [10, 70, -30], degrees=True)
    flipped = Rotation.from_rotvec(np.radians(60) * np.array([0.0, 0.6, 0.8])) * truth
    errors = {}
    for refined in (True, False):
        fusion = TrackFusion(FusionConfig(rotation_gate_deg=30.0, max_outliers=3))
        for _ in range(10):
            fusion.update(4, _posed(truth), ROTATION_COV, np.eye(4), refined=refined)
        outcome = fusion.update(4, _posed(flipped), ROTATION_COV, np.eye(4), refined=refined)
        assert not outcome.outlier and not outcome.restarted  # its translation was fused
        errors[refined] = _rotation_error_deg(outcome.pose, truth)
    assert errors[True] < 0.5
    assert 60 / 12 < errors[False] < 60 / 10  # the Kalman mean of 11 equal-weighted estimates, near 60 / 11


def test_a_wrong_first_rotation_or_a_turned_object_is_followed_after_max_outliers() -> None:
    """Depth-refined estimates of a track whose first rotation was wrong, then of an object turned
    90 degrees in place: each time, after ``max_outliers`` estimates in a row the fused rotation is
    the new one, and the position state is kept (no track restart)."""
    config = FusionConfig(rotation_gate_deg=30.0, max_outliers=3)
    fusion = TrackFusion(config)
    truth = Rotation.from_euler("xyz", [-20, 15, 100], degrees=True)
    wrong = Rotation.from_euler("z", 120, degrees=True) * truth
    turned = Rotation.from_euler("x", 90, degrees=True) * truth
    fusion.update(9, _posed(wrong), ROTATION_COV, np.eye(4), refined=True)
    errors = [_rotation_error_deg(fusion.update(9, _posed(truth), ROTATION_COV, np.eye(4), refined=True).pose, truth)
              for _ in range(5)]
    assert min(errors[: config.max_outliers - 1]) > 100 and max(errors[config.max_outliers - 1:]) < 1e-6
    outcomes = [fusion.update(9, _posed(turned), ROTATION_COV, np.eye(4), refined=True) for _ in range(5)]
    turned_errors = [_rotation_error_deg(o.pose, turned) for o in outcomes]
    assert min(turned_errors[: config.max_outliers - 1]) > 80 and max(turned_errors[config.max_outliers - 1:]) < 1e-6
    assert not any(o.restarted or o.outlier for o in outcomes)
    assert fusion.tracks[9].fused == 11  # one track throughout: every position fused


finite = st.floats(-1e3, 1e3, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(arrays(np.float64, 3, elements=finite), arrays(np.float64, 3, elements=st.floats(-4, 4)),
                          arrays(np.float64, 3, elements=st.floats(-4, 4)), arrays(np.float64, 3, elements=finite),
                          st.floats(1e-4, 10.0), st.floats(1e-4, 10.0), st.floats(1e-3, 3.0), st.integers(1, 3),
                          st.booleans()),
                min_size=1, max_size=25))
def test_any_sequence_leaves_the_fused_pose_finite_and_its_covariance_spd(steps: list) -> None:
    fusion = TrackFusion()
    for position, object_turn, camera_turn, camera_position, along, lateral, rotation_sigma, track, refined in steps:
        estimate = np.eye(4)
        estimate[:3, :3] = Rotation.from_rotvec(object_turn).as_matrix()
        estimate[:3, 3] = position
        camera = np.eye(4)
        camera[:3, :3] = Rotation.from_rotvec(camera_turn).as_matrix()
        camera[:3, 3] = camera_position
        covariance = pose_covariance(ray_covariance(position, along, lateral), rotation_sigma)
        outcome = fusion.update(track, estimate, covariance, camera, refined=refined)
        assert np.all(np.isfinite(outcome.pose)) and np.all(np.isfinite(outcome.covariance))
        np.testing.assert_allclose(outcome.pose[:3, :3] @ outcome.pose[:3, :3].T, np.eye(3), atol=1e-6)
        np.testing.assert_allclose(outcome.covariance, outcome.covariance.T, atol=1e-12)
        assert np.linalg.eigvalsh(outcome.covariance).min() > 0
