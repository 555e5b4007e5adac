"""The fusion's gating on what it is for: an object pushed across the table while the camera
moves. With depth and fusion on, its track restarts while it moves, its error is back under 2 cm
within 10 frames of it stopping, and no other object's track is disturbed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from videopose_ros.data.synthetic import SynthConfig, SyntheticSequence, generate_dataset
from videopose_ros.data.ycb_video import list_frames, load_classes, load_frame, load_model_points
from videopose_ros.evaluate import engine_frame
from videopose_ros.inference.engine import PoseEstimator
from videopose_ros.inference.frames import EngineConfig
from videopose_ros.model import ModelConfig, VideoPose

TINY = ModelConfig(input_height=96, input_width=128, width=0.125, embed_channels=8, decoder_channels=8,
                   memory_channels=8, fused_channels=16, head_width=32)
CONFIG = SynthConfig(sequences=1, frames=45, seed=21, width=320, height=240, moving_object=True)


@pytest.fixture(scope="module")
def pushed_scene(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("pushed")
    generate_dataset(root, CONFIG, progress=False, workers=1)
    return root


def test_the_pushed_object_moves_only_during_the_push_and_the_rest_stay(pushed_scene: Path) -> None:
    sequence = SyntheticSequence(CONFIG, 0)
    push = sequence.push
    classes = load_classes(pushed_scene)
    frames = [load_frame(pushed_scene, f, classes) for f in list_frames(pushed_scene, "0000")]
    moved = sequence.objects[0].class_id

    def world_position(frame, class_id: int) -> np.ndarray | None:
        rows = np.flatnonzero(frame.class_ids == class_id)
        if not len(rows):
            return None
        return (np.linalg.inv(frame.camera_pose) @ frame.poses[rows[0]])[:3, 3]

    before, after = world_position(frames[push.start], moved), world_position(frames[push.stop], moved)
    assert 0.12 <= np.linalg.norm(after - before) <= 0.18
    np.testing.assert_allclose(world_position(frames[-1], moved), after, atol=1e-9)
    for other in sequence.objects[1:]:
        seen = [p for p in (world_position(f, other.class_id) for f in frames) if p is not None]
        np.testing.assert_allclose(seen, [seen[0]] * len(seen), atol=1e-9)


def test_fusion_restarts_the_pushed_track_and_recovers_within_ten_frames(pushed_scene: Path) -> None:
    sequence = SyntheticSequence(CONFIG, 0)
    push, moved = sequence.push, sequence.objects[0].class_id
    classes = load_classes(pushed_scene)
    torch.manual_seed(0)
    points = {name: load_model_points(pushed_scene, name) for name in classes}
    engine = PoseEstimator(VideoPose(TINY), classes, EngineConfig(use_depth=True, fusion="static"),
                           model_points=points)
    errors: dict[int, list[float]] = {}
    tracks: dict[int, set[int]] = {}
    for index, frame_id in enumerate(list_frames(pushed_scene, "0000")):
        frame = load_frame(pushed_scene, frame_id, classes)
        for pose in engine.step(engine_frame(frame, classes, "gt", depth=True)):
            row = int(np.flatnonzero(frame.class_ids == pose.class_id)[0])
            error = float(np.linalg.norm(pose.translation - frame.poses[row][:3, 3]))
            errors.setdefault(pose.class_id, [np.nan] * 45)[index] = error
            if index >= 5:
                tracks.setdefault(pose.class_id, set()).add(pose.track_id)
    assert engine.stats.fusion_restarts >= 1
    settled = errors[moved][push.stop + 10:]
    assert np.nanmax(settled) < 0.02, errors[moved]
    for class_id, values in errors.items():
        if class_id == moved:
            continue
        assert len(tracks[class_id]) == 1, f"class {class_id}: tracks {tracks[class_id]}"
        assert np.nanmedian(values[push.start:]) < 0.02, (class_id, values)
