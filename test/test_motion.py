"""The odometry buffer the node takes camera poses from: interpolation, SLERP, and no answer
where the samples do not cover the stamp."""

from __future__ import annotations

import numpy as np
import pytest

from videopose_ros.inference.motion import PoseBuffer


def _rz(degrees: float) -> np.ndarray:
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _world_to_camera(position: tuple[float, float, float], degrees: float) -> np.ndarray:
    """The inverse of the camera -> world pose with this position and rotation about z."""
    camera_to_world = np.eye(4)
    camera_to_world[:3, :3], camera_to_world[:3, 3] = _rz(degrees), position
    return np.linalg.inv(camera_to_world)


def test_position_is_interpolated_linearly_and_rotation_at_a_constant_rate() -> None:
    buffer = PoseBuffer()
    buffer.add(10.0, _world_to_camera((0.0, 0.0, 0.0), 0.0))
    buffer.add(10.4, _world_to_camera((1.0, 2.0, 0.0), 90.0))
    # a quarter of the way: a quarter of the path and of the 90 degree turn about the fixed axis
    np.testing.assert_allclose(buffer.at(10.1), _world_to_camera((0.25, 0.5, 0.0), 22.5), atol=1e-9)
    np.testing.assert_allclose(buffer.at(10.4), _world_to_camera((1.0, 2.0, 0.0), 90.0), atol=1e-12)
    assert buffer.newest() == 10.4 and len(buffer) == 2


def test_no_answer_outside_the_samples_or_across_a_gap() -> None:
    buffer = PoseBuffer(max_interval_s=0.5, tolerance_s=0.02)
    assert buffer.at(1.0) is None  # empty
    buffer.add(1.0, _world_to_camera((0.0, 0.0, 0.0), 0.0))
    buffer.add(2.0, _world_to_camera((1.0, 0.0, 0.0), 0.0))  # a second apart: a gap
    assert buffer.at(1.5) is None
    np.testing.assert_allclose(buffer.at(2.015), _world_to_camera((1.0, 0.0, 0.0), 0.0))  # within tolerance
    assert buffer.at(2.03) is None and buffer.at(0.97) is None


def test_an_older_sample_restarts_the_buffer_and_old_ones_expire() -> None:
    buffer = PoseBuffer(horizon_s=1.0)
    for stamp in (0.0, 0.4, 0.8, 1.2):
        buffer.add(stamp, _world_to_camera((stamp, 0.0, 0.0), 0.0))
    assert len(buffer) == 3 and buffer.at(0.0) is None  # 0.0 is more than 1 s before 1.2
    buffer.add(0.1, _world_to_camera((5.0, 0.0, 0.0), 0.0))  # a bag loop
    assert len(buffer) == 1 and buffer.newest() == 0.1
    np.testing.assert_allclose(buffer.at(0.1), _world_to_camera((5.0, 0.0, 0.0), 0.0))


def test_a_pose_that_is_not_finite_is_refused_and_changes_nothing() -> None:
    buffer = PoseBuffer()
    buffer.add(1.0, _world_to_camera((0.0, 0.0, 0.0), 0.0))
    bad = _world_to_camera((0.0, 0.0, 0.0), 0.0)
    bad[0, 3] = np.nan
    with pytest.raises(ValueError, match="not finite"):
        buffer.add(1.1, bad)
    assert len(buffer) == 1 and buffer.newest() == 1.0
