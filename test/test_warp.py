"""Geometric warping of the recurrent memory with the camera motion."""

from __future__ import annotations

import torch

from videopose_ros.geometry import make_pose
from videopose_ros.model.warp import roi_cell_centres, warp_memory

K = torch.tensor([[500.0, 0.0, 160.0], [0.0, 500.0, 120.0], [0.0, 0.0, 1.0]], dtype=torch.float64)
P = 7


def _camera_at(x: float) -> torch.Tensor:
    """World->camera pose of a camera looking along world +z from (x, 0, 0)."""
    return make_pose(torch.eye(3, dtype=torch.float64), torch.tensor([-x, 0.0, 0.0], dtype=torch.float64))


def test_identity_motion_and_same_box_return_the_memory_unchanged() -> None:
    torch.manual_seed(0)
    memory = torch.randn(3, 5, P, P, dtype=torch.float64)
    boxes = torch.tensor([[10.0, 20.0, 80.0, 90.0], [100.0, 50.0, 130.0, 120.0], [0.0, 0.0, 320.0, 240.0]],
                         dtype=torch.float64)
    depth = torch.rand(3, P, P, dtype=torch.float64) + 0.5
    pose = _camera_at(0.3).expand(3, 4, 4)
    warped = warp_memory(memory, boxes, boxes, depth, K.expand(3, 3, 3), pose, pose)
    torch.testing.assert_close(warped, memory, rtol=0, atol=1e-10)


def test_sideways_motion_moves_a_feature_blob_where_geometry_says() -> None:
    """A fronto-parallel plane at depth Z; the camera moves right by b, so image content moves
    left by fx * b / Z pixels. Choose b for exactly two cells: the blob must move two cells left."""
    Z = 0.8
    box = torch.tensor([[60.0, 40.0, 200.0, 180.0]], dtype=torch.float64)  # 20 px cells
    cell = 140.0 / P
    b = 2 * cell * Z / K[0, 0].item()
    memory = torch.zeros(1, 1, P, P, dtype=torch.float64)
    memory[0, 0, 3, 4] = 1.0  # previous frame: row 3, column 4
    warped = warp_memory(memory, box, box, torch.full((1, P, P), Z, dtype=torch.float64), K[None],
                         _camera_at(0.0)[None], _camera_at(b)[None])
    expected = torch.zeros_like(memory)
    expected[0, 0, 3, 2] = 1.0
    torch.testing.assert_close(warped, expected, rtol=0, atol=1e-9)


def test_cells_that_come_from_outside_the_previous_roi_read_zeros() -> None:
    Z, cell = 1.0, 10.0
    box = torch.tensor([[0.0, 0.0, P * cell, P * cell]], dtype=torch.float64)
    b = 3 * cell * Z / K[0, 0].item()  # content moves 3 cells left: the right 3 columns come from outside
    memory = torch.ones(1, 2, P, P, dtype=torch.float64)
    warped = warp_memory(memory, box, box, torch.full((1, P, P), Z, dtype=torch.float64), K[None],
                         _camera_at(0.0)[None], _camera_at(b)[None])
    torch.testing.assert_close(warped[..., : P - 3], torch.ones(1, 2, P, P - 3, dtype=torch.float64))
    assert warped[..., P - 3 :].abs().max() < 1e-9


def test_box_change_follows_the_object_and_points_behind_the_camera_read_zero() -> None:
    memory = torch.randn(1, 3, P, P, dtype=torch.float64)
    prev_box = torch.tensor([[50.0, 50.0, 120.0, 120.0]], dtype=torch.float64)
    box = prev_box + 30.0  # the same content, detected 30 px further right and down
    Z = 1.0
    shift = 30.0 * Z / K[0, 0].item()
    # camera moves up-left by the amount that shifts the image content by +30 px in u and v
    prev_pose = make_pose(torch.eye(3, dtype=torch.float64), torch.zeros(3, dtype=torch.float64))
    pose = make_pose(torch.eye(3, dtype=torch.float64), torch.tensor([shift, shift, 0.0], dtype=torch.float64))
    depth = torch.full((1, P, P), Z, dtype=torch.float64)
    warped = warp_memory(memory, prev_box, box, depth, K[None], prev_pose[None], pose[None])
    torch.testing.assert_close(warped, memory, rtol=0, atol=1e-9)
    zero_depth = warp_memory(memory, prev_box, box, torch.zeros(1, P, P, dtype=torch.float64), K[None],
                             prev_pose[None], pose[None])
    assert zero_depth.abs().max() == 0


def test_cell_centres_and_gradients() -> None:
    centres = roi_cell_centres(torch.tensor([[0.0, 10.0, 7.0, 24.0]]), P)
    assert centres.shape == (1, P, P, 2)
    torch.testing.assert_close(centres[0, 0, 0], torch.tensor([0.5, 11.0]))
    torch.testing.assert_close(centres[0, -1, -1], torch.tensor([6.5, 23.0]))
    memory = torch.randn(1, 2, P, P, requires_grad=True)
    box = torch.tensor([[10.0, 10.0, 80.0, 80.0]])
    pose = torch.eye(4)[None]
    warp_memory(memory, box, box + 5, torch.ones(1, P, P), K.float()[None], pose, pose).sum().backward()
    assert memory.grad is not None and memory.grad.abs().sum() > 0
