"""The overlay drawn for ~/overlay and the demo GIF: axes and box where the pinhole model puts them."""

from __future__ import annotations

import numpy as np

from videopose_ros.inference.frames import ObjectPose
from videopose_ros.overlay import AXIS_M, draw_overlay

K = np.array([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]])


def _pose(translation: tuple[float, float, float]) -> ObjectPose:
    return ObjectPose(1, "003_cracker_box", 7, np.eye(3), np.array([1.0, 0.0, 0.0, 0.0]), np.array(translation),
                      np.zeros(4), 0.9)


def _pixel(x: float, y: float, z: float) -> tuple[int, int]:
    """(row, column) of a camera-frame point by u = fx x / z + cx, v = fy y / z + cy."""
    return round(K[1, 1] * y / z + K[1, 2]), round(K[0, 0] * x / z + K[0, 2])


def test_axes_and_box_are_drawn_at_their_projections_on_a_copy() -> None:
    rgb = np.zeros((480, 640, 3), dtype=np.uint8)
    out = draw_overlay(rgb, K, [_pose((0.0, 0.0, 1.0))], {"003_cracker_box": np.array([0.1, 0.1, 0.1])})
    assert not rgb.any()  # the input is left as it was
    row, col = _pixel(AXIS_M / 2, 0.0, 1.0)  # halfway along the x axis: red
    assert out[row, col, 0] > 200 and out[row, col, 1] < 60 and out[row, col, 2] < 60
    row, col = _pixel(0.0, AXIS_M / 2, 1.0)  # halfway along the y axis: green
    assert out[row, col, 1] > 200 and out[row, col, 0] < 60 and out[row, col, 2] < 60
    row, col = _pixel(0.0, -0.05, 0.95)  # the middle of the box's near top edge: yellow
    patch = out[row - 1:row + 2, col - 1:col + 2].reshape(-1, 3).astype(int)
    assert (patch[:, 0] + patch[:, 1] - 2 * patch[:, 2]).max() > 300
    assert not out[:150].any() and not out[330:].any()  # nothing far from the object


def test_a_pose_behind_the_camera_draws_nothing_and_ground_truth_is_white() -> None:
    rgb = np.full((480, 640, 3), 40, dtype=np.uint8)
    assert np.array_equal(draw_overlay(rgb, K, [_pose((0.0, 0.0, -1.0))], {}), rgb)
    truth = np.eye(4)
    truth[:3, 3] = (0.0, 0.0, 1.0)
    out = draw_overlay(rgb, K, [], {"003_cracker_box": np.array([0.1, 0.1, 0.1])},
                       truth=[("003_cracker_box", truth)])
    row, col = _pixel(0.0, -0.05, 0.95)
    patch = out[row - 1:row + 2, col - 1:col + 2].reshape(-1, 3).astype(int)
    assert patch.min(axis=1).max() > 200  # white: all three channels high
