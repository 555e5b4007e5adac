"""Per-track memory: association by class and box overlap, zero memory for new tracks, ageing."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from videopose_ros.inference.tracks import TrackMemory
from videopose_ros.model import TemporalState

SHAPE = (2, 3, 3)


def _state(boxes: np.ndarray, fill: list[float], pose_shift: float = 0.0) -> TemporalState:
    memory = torch.stack([torch.full(SHAPE, v) for v in fill])
    pose = torch.eye(4).repeat(len(fill), 1, 1)
    pose[:, 0, 3] = pose_shift
    return TemporalState(memory, torch.as_tensor(boxes, dtype=torch.float32), pose)


def test_rois_continue_the_overlapping_track_of_their_class() -> None:
    memory = TrackMemory(min_iou=0.3)
    boxes = np.array([[0, 0, 10, 10], [20, 20, 30, 30]], dtype=float)
    first = memory.associate(np.array([3, 5]), boxes)
    assert first == [1, 2]
    memory.update(first, np.array([3, 5]), _state(boxes, [1.0, 2.0], pose_shift=0.1))
    # next frame: class 5 moved a little, class 3 jumped away (a new track), a new class 9 appeared
    moved = np.array([[50, 50, 60, 60], [21, 20, 31, 30], [0, 0, 10, 10]], dtype=float)
    ids = memory.associate(np.array([3, 5, 9]), moved)
    assert ids[1] == 2 and ids[0] not in (1, 2) and ids[2] not in (1, 2, ids[0])
    state = memory.state(ids, torch.as_tensor(moved, dtype=torch.float32), torch.eye(4), SHAPE)
    assert state is not None
    assert torch.all(state.memory[1] == 2.0) and torch.all(state.memory[0] == 0) and torch.all(state.memory[2] == 0)
    torch.testing.assert_close(state.boxes[1], torch.tensor([20.0, 20.0, 30.0, 30.0]))  # where the memory was
    assert float(state.camera_pose[1, 0, 3]) == pytest.approx(0.1) and float(state.camera_pose[0, 0, 3]) == 0.0


def test_same_class_rois_do_not_share_a_track_and_the_best_scored_one_goes_first() -> None:
    memory = TrackMemory(min_iou=0.1)
    memory.update([1], np.array([4]), _state(np.array([[0, 0, 10, 10]]), [1.0]))
    memory._next_id = 2
    ids = memory.associate(np.array([4, 4]), np.array([[0, 0, 9, 10], [1, 0, 10, 10]], dtype=float),
                           scores=np.array([0.2, 0.9]))
    assert ids[1] == 1 and ids[0] == 2


def test_tracks_expire_after_max_absent_frames_and_reset_forgets_all() -> None:
    memory = TrackMemory(max_absent=2)
    box = np.array([[0, 0, 10, 10]], dtype=float)
    memory.update(memory.associate(np.array([3]), box), np.array([3]), _state(box, [1.0]))
    memory.age()
    memory.age()
    assert memory.associate(np.array([3]), box) == [1]  # absent 2 frames: still there
    memory.age()
    assert 1 not in memory.tracks  # absent 3 > 2: dropped
    memory.update(memory.associate(np.array([3]), box), np.array([3]), _state(box, [1.0]))
    memory.reset()
    assert memory.tracks == {} and memory.associate(np.array([3]), box) == [1]


def test_no_state_without_history_or_for_a_memoryless_model() -> None:
    memory = TrackMemory()
    box = np.array([[0, 0, 10, 10]], dtype=float)
    ids = memory.associate(np.array([3]), box)
    assert memory.state(ids, torch.as_tensor(box, dtype=torch.float32), torch.eye(4), SHAPE) is None
    memory.update(ids, np.array([3]), _state(box, [1.0]))
    assert memory.state(ids, torch.as_tensor(box, dtype=torch.float32), torch.eye(4), None) is None
