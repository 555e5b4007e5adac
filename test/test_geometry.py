"""geometry.py against scipy.spatial.transform, OpenCV's projection and direct formulas."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from videopose_ros import geometry as g

K = np.array([[1066.778, 0.0, 312.9869], [0.0, 1067.487, 241.3109], [0.0, 0.0, 1.0]])


def _scipy_wxyz(rot: Rotation) -> np.ndarray:
    xyzw = rot.as_quat()  # scipy is scalar-last
    wxyz = np.concatenate([xyzw[..., 3:], xyzw[..., :3]], axis=-1)
    return np.where(wxyz[..., :1] < 0, -wxyz, wxyz)


@pytest.fixture
def rotations() -> Rotation:
    rng = np.random.default_rng(3)
    special = Rotation.from_rotvec([[np.pi, 0, 0], [0, np.pi, 0], [0, 0, np.pi], [0, 0, 0], [np.pi * 0.999, 0.1, 0]])
    return Rotation.concatenate([special, Rotation.random(200, random_state=rng.integers(1 << 31))])


def test_quat_to_matrix_matches_scipy(rotations: Rotation) -> None:
    q = _scipy_wxyz(rotations)
    np.testing.assert_allclose(g.quat_to_matrix(q), rotations.as_matrix(), atol=1e-12)


def test_matrix_to_quat_matches_scipy_including_half_turns(rotations: Rotation) -> None:
    q = g.matrix_to_quat(rotations.as_matrix())
    expected = _scipy_wxyz(rotations)
    # q and -q are the same rotation; at w == 0 either sign may come out.
    same = np.minimum(np.abs(q - expected).max(-1), np.abs(q + expected).max(-1))
    assert same.max() < 1e-9
    assert np.all(q[:, 0] >= 0)


def test_quat_to_matrix_normalises_its_input() -> None:
    q = np.array([2.0, 0.0, 0.0, 2.0])  # 90 degrees about z, norm 2*sqrt(2)
    np.testing.assert_allclose(g.quat_to_matrix(q), Rotation.from_euler("z", 90, degrees=True).as_matrix(), atol=1e-12)


def test_quat_multiply_is_rotation_composition(rotations: Rotation) -> None:
    a, b = rotations[:100], rotations[100:200]
    product = g.quat_multiply(_scipy_wxyz(a), _scipy_wxyz(b))
    np.testing.assert_allclose(g.quat_to_matrix(product), (a * b).as_matrix(), atol=1e-12)


def test_torch_and_numpy_agree_batched(rotations: Rotation) -> None:
    R = rotations.as_matrix()[:200].reshape(20, 10, 3, 3)
    q_np = g.matrix_to_quat(R)
    q_t = g.matrix_to_quat(torch.from_numpy(R))
    assert isinstance(q_t, torch.Tensor) and q_t.shape == (20, 10, 4)
    np.testing.assert_allclose(q_t.numpy(), q_np, atol=1e-12)
    np.testing.assert_allclose(g.quat_to_matrix(q_t).numpy(), R, atol=1e-12)
    T = g.make_pose(torch.from_numpy(R), torch.ones(20, 10, 3, dtype=torch.float64))
    np.testing.assert_allclose(g.invert_pose(T).numpy(), np.linalg.inv(T.numpy()), atol=1e-12)


def test_matrix_to_quat_passes_gradients() -> None:
    R = torch.from_numpy(Rotation.random(4, random_state=0).as_matrix()).requires_grad_(True)
    g.matrix_to_quat(R).sum().backward()
    assert R.grad is not None and torch.isfinite(R.grad).all()


def _random_poses(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return g.make_pose(Rotation.random(n, random_state=seed).as_matrix(), rng.normal(size=(n, 3)))


def test_invert_and_compose_match_matrix_algebra() -> None:
    A, B = _random_poses(10, 1), _random_poses(10, 2)
    np.testing.assert_allclose(g.invert_pose(A), np.linalg.inv(A), atol=1e-12)
    np.testing.assert_allclose(g.compose(A, B, A), A @ B @ A, atol=1e-12)
    np.testing.assert_allclose(g.compose(A, g.invert_pose(A)), np.broadcast_to(np.eye(4), A.shape), atol=1e-12)


def test_relative_motion_maps_camera_a_points_into_camera_b() -> None:
    world_to_a, world_to_b = _random_poses(1, 4)[0], _random_poses(1, 5)[0]
    X_world = np.random.default_rng(0).normal(size=(50, 3))
    X_a = g.transform_points(world_to_a, X_world)
    X_b = g.transform_points(world_to_b, X_world)
    np.testing.assert_allclose(g.transform_points(g.relative_motion(world_to_a, world_to_b), X_a), X_b, atol=1e-12)


def test_project_matches_opencv_and_backproject_inverts_it() -> None:
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(-0.3, 0.3, 100), rng.uniform(-0.3, 0.3, 100), rng.uniform(0.4, 2.0, 100)])
    uv = g.project(pts, K)
    reference, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), K, None)
    np.testing.assert_allclose(uv, reference[:, 0, :], atol=1e-9)
    np.testing.assert_allclose(g.backproject(uv, pts[:, 2], K), pts, atol=1e-12)


def test_translation_from_center_solves_the_paper_equation() -> None:
    t = np.array([[0.1, -0.05, 0.9], [-0.2, 0.1, 1.4]])
    centre, tz = g.center_from_translation(t, K)
    # c = (fx Tx / Tz + px, fy Ty / Tz + py), written out independently
    np.testing.assert_allclose(centre[:, 0], K[0, 0] * t[:, 0] / t[:, 2] + K[0, 2])
    np.testing.assert_allclose(centre[:, 1], K[1, 1] * t[:, 1] / t[:, 2] + K[1, 2])
    np.testing.assert_allclose(tz, t[:, 2])
    np.testing.assert_allclose(g.translation_from_center(centre, tz, K), t, atol=1e-12)
    t_torch = g.translation_from_center(torch.from_numpy(centre), torch.from_numpy(tz), torch.from_numpy(K))
    np.testing.assert_allclose(t_torch.numpy(), t, atol=1e-12)


def test_look_at_faces_the_target_with_image_y_down() -> None:
    eye, target = np.array([1.0, 0.5, 0.8]), np.array([0.0, 0.0, 0.1])
    T = g.look_at(eye, target)
    centre = g.transform_points(T, target[None])[0]
    assert centre[2] > 0 and np.allclose(centre[:2], 0, atol=1e-12)
    above = g.transform_points(T, (target + np.array([0, 0, 0.1]))[None])[0]
    assert above[1] < 0  # higher in the world is up in the image (smaller v)
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(T[:3, :3]), 1.0)


@given(st.lists(st.tuples(st.floats(-500, 500), st.floats(-500, 500), st.floats(0.1, 400), st.floats(0.1, 400)),
                min_size=1, max_size=8), st.floats(0.0, 1.0))
def test_grow_boxes_keeps_the_centre_and_scales_the_sides(rows: list, share: float) -> None:
    x, y, w, h = np.array(rows).T
    boxes = np.stack([x, y, x + w, y + h], axis=1)
    grown = g.grow_boxes(boxes, share)
    np.testing.assert_allclose(grown[:, :2] + grown[:, 2:], boxes[:, :2] + boxes[:, 2:], atol=1e-9)
    np.testing.assert_allclose(grown[:, 2] - grown[:, 0], w * (1 + share), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(grown[:, 3] - grown[:, 1], h * (1 + share), rtol=1e-9, atol=1e-9)
