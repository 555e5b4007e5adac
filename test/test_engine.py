"""The streaming engine: resizing to the model input, tracks and memory across frames, the
reasons memory resets, external boxes, and bad input."""

from __future__ import annotations

import logging
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from videopose_ros.data.ycb_video import list_frames, load_classes, load_frame
from videopose_ros.geometry import quat_to_matrix, scale_intrinsics, scale_pixels
from videopose_ros.inference.engine import PoseEstimator
from videopose_ros.inference.frames import EngineConfig, EngineFrame, ExternalBox
from videopose_ros.inference.proposals import box_iou
from videopose_ros.model import ModelConfig, Rois, VideoPose
from videopose_ros.model.checkpoint import save_checkpoint

TINY = ModelConfig(input_height=96, input_width=128, width=0.125, embed_channels=8, decoder_channels=8,
                   memory_channels=8, fused_channels=16, head_width=32)


@pytest.fixture(scope="module")
def model() -> VideoPose:
    torch.manual_seed(0)
    net = VideoPose(TINY).eval()
    torch.nn.init.normal_(net.heads.rot_out.weight, std=0.3)  # outputs that depend on the features
    torch.nn.init.normal_(net.heads.trans_z.weight, std=0.05)
    return net


def _frames(root: Path, classes: list[str]) -> list:
    return [load_frame(root, f, classes) for f in list_frames(root, "0000")]


def _external(frame, classes) -> list[ExternalBox]:
    edges = frame.boxes + np.array([-0.5, -0.5, 0.5, 0.5])
    return [ExternalBox(classes[c - 1], b, 0.9) for c, b in zip(frame.class_ids, edges, strict=True)]


def test_any_image_size_gives_what_the_model_gives_on_its_own_input(synthetic_root: Path, model: VideoPose) -> None:
    classes = load_classes(synthetic_root)
    frame = _frames(synthetic_root, classes)[0]
    big = cv2.resize(frame.rgb, (640, 480), interpolation=cv2.INTER_NEAREST)
    K_big = scale_intrinsics(frame.K, 2.0, 2.0)
    boxes_big = [ExternalBox(b.class_name, scale_pixels(b.box, 2.0, 2.0), b.score) for b in _external(frame, classes)]
    engine = PoseEstimator(model, classes, EngineConfig(roi_growth=0.0))  # grown ROIs: their own test below
    poses = engine.step(EngineFrame(big, K_big, 0.0, frame.camera_pose, boxes_big))
    # the same by hand: resize to 128x96, scale K and the boxes, one model step without memory
    sx, sy = 128 / 640, 96 / 480
    small = cv2.resize(big, (128, 96), interpolation=cv2.INTER_AREA)
    image = torch.from_numpy(small).permute(2, 0, 1)[None].float() / 255
    K = torch.as_tensor(scale_intrinsics(K_big, sx, sy), dtype=torch.float32)[None]
    boxes = torch.as_tensor(np.stack([scale_pixels(b.box, sx, sy) for b in boxes_big]), dtype=torch.float32)
    rois = Rois(boxes, torch.zeros(len(boxes), dtype=torch.long), torch.as_tensor(frame.class_ids))
    with torch.no_grad():
        out = model.step(image, K, torch.as_tensor(frame.camera_pose, dtype=torch.float32)[None], rois)
    by_class = {p.class_id: p for p in poses}
    for i, class_id in enumerate(frame.class_ids):
        np.testing.assert_allclose(by_class[class_id].translation, out.pose.translation[i].double(), atol=1e-5)
        np.testing.assert_allclose(by_class[class_id].rotation, quat_to_matrix(out.pose.quaternion[i].double()),
                                   atol=1e-5)
        np.testing.assert_allclose(by_class[class_id].box, boxes_big[i].box, atol=1e-9)  # input-image pixels
        q = by_class[class_id].quaternion
        np.testing.assert_allclose(quat_to_matrix(q), by_class[class_id].rotation, atol=1e-9)


def test_tracks_keep_their_ids_and_memory_changes_the_output(synthetic_root: Path, model: VideoPose) -> None:
    classes = load_classes(synthetic_root)
    frames = _frames(synthetic_root, classes)
    engine = PoseEstimator(model, classes)
    ids, boxes = [], []
    first = None
    for i, frame in enumerate(frames):
        poses = engine.step(EngineFrame(frame.rgb, frame.K, i / 30, frame.camera_pose, _external(frame, classes)))
        ids.append({p.class_id: p.track_id for p in poses})
        boxes.append({p.class_id: p.box for p in poses})
        if i == 1:
            first = {p.class_id: p.translation for p in poses}
    continued = 0
    for i in range(1, len(frames)):
        for c in set(ids[i]) & set(ids[i - 1]):
            overlap = box_iou(boxes[i][c][None], boxes[i - 1][c][None])[0, 0]
            if overlap >= 0.3:  # the object's box moved little: the same track goes on
                assert ids[i][c] == ids[i - 1][c]
                continued += 1
            elif overlap < 0.1:  # it jumped (e.g. nearly hidden): a new track
                assert ids[i][c] != ids[i - 1][c]
    assert continued >= 10
    all_ids = [t for d in ids for t in d.values()]
    assert len(set(all_ids)) < len(all_ids) / 2
    # the same frame 1 without history differs: the memory is used
    fresh = PoseEstimator(model, classes)
    alone = {p.class_id: p.translation for p in fresh.step(EngineFrame(frames[1].rgb, frames[1].K, 0.0,
                                                                        frames[1].camera_pose,
                                                                        _external(frames[1], classes)))}
    assert any(not np.allclose(alone[c], first[c]) for c in alone)


def test_grown_rois_are_what_the_network_sees_and_the_outputs_keep_the_detectors_boxes(
        synthetic_root: Path, model: VideoPose) -> None:
    """``roi_growth`` on a stream with memory gives the poses (and track ids) of boxes grown by hand
    (width and height by the share, about the centre), while the published boxes stay as given."""
    classes = load_classes(synthetic_root)
    frames = _frames(synthetic_root, classes)[:4]
    share = 0.1
    growing = PoseEstimator(model, classes, EngineConfig(roi_growth=share))
    by_hand = PoseEstimator(model, classes, EngineConfig(roi_growth=0.0))
    plain = PoseEstimator(model, classes)
    moved = False
    for i, frame in enumerate(frames):
        given = _external(frame, classes)
        grown = []
        for det in given:
            (x1, y1, x2, y2), (w, h) = det.box, det.box[2:] - det.box[:2]
            grown.append(ExternalBox(det.class_name, np.array([x1 - share * w / 2, y1 - share * h / 2,
                                                               x2 + share * w / 2, y2 + share * h / 2]), det.score))
        out = growing.step(EngineFrame(frame.rgb, frame.K, i / 30, frame.camera_pose, given))
        ref = by_hand.step(EngineFrame(frame.rgb, frame.K, i / 30, frame.camera_pose, grown))
        tight = plain.step(EngineFrame(frame.rgb, frame.K, i / 30, frame.camera_pose, given))
        assert [p.class_id for p in out] == [p.class_id for p in ref]
        boxes = {d.class_name: d.box for d in given}
        for a, b, c in zip(out, ref, tight, strict=True):
            assert a.track_id == b.track_id
            np.testing.assert_allclose(a.translation, b.translation, atol=1e-5)
            np.testing.assert_allclose(a.rotation, b.rotation, atol=1e-5)
            np.testing.assert_allclose(a.box, boxes[a.class_name], atol=1e-9)
            moved |= not (np.allclose(a.translation, c.translation, atol=1e-4)
                          and np.allclose(a.rotation, c.rotation, atol=1e-4))
    assert moved  # the growth reached the network
    with pytest.raises(ValueError, match="roi_growth"):
        EngineConfig(roi_growth=-0.1)


def test_a_warmed_up_engine_streams_as_a_fresh_one(synthetic_root: Path, model: VideoPose) -> None:
    classes = load_classes(synthetic_root)
    frames = _frames(synthetic_root, classes)
    fresh, warmed = PoseEstimator(model, classes), PoseEstimator(model, classes)
    warmed.warm_up(max_objects=3)
    assert warmed.stats.frames == 0 and not warmed.memory.tracks
    for i, frame in enumerate(frames):
        inputs = EngineFrame(frame.rgb, frame.K, i / 30, frame.camera_pose, _external(frame, classes))
        expected, got = fresh.step(inputs), warmed.step(inputs)
        assert [(p.class_id, p.track_id) for p in got] == [(p.class_id, p.track_id) for p in expected]
        for a, b in zip(got, expected, strict=True):
            np.testing.assert_allclose(a.translation, b.translation, atol=1e-6)
    assert warmed.stats.frames == len(frames) and sum(warmed.stats.resets.values()) == 0


def test_a_dense_stage_run_ahead_gives_the_same_stream(synthetic_root: Path, model: VideoPose) -> None:
    """The node runs an image's dense stage while its partners are on their way: the rest of the
    step must then give exactly what one whole step gives, memory and tracks included."""
    classes = load_classes(synthetic_root)
    frames = _frames(synthetic_root, classes)
    whole, ahead = PoseEstimator(model, classes), PoseEstimator(model, classes)
    for i, frame in enumerate(frames):
        boxes = _external(frame, classes) if i % 2 else None  # detections and the label head
        inputs = EngineFrame(frame.rgb, frame.K, i / 30, frame.camera_pose, boxes)
        expected = whole.step(inputs)
        got = ahead.step(inputs, ahead.encode(frame.rgb))
        assert [(p.class_id, p.track_id) for p in got] == [(p.class_id, p.track_id) for p in expected]
        for a, b in zip(got, expected, strict=True):
            np.testing.assert_allclose(a.translation, b.translation, atol=1e-6)
            np.testing.assert_allclose(a.rotation, b.rotation, atol=1e-6)
            np.testing.assert_allclose(a.box, b.box, atol=1e-9)
        assert ahead.timings["dense"] > 0 and set(ahead.timings) == set(whole.timings)
    other = ahead.encode(frames[0].rgb.copy())
    with pytest.raises(ValueError, match="another frame"):
        ahead.step(EngineFrame(frames[0].rgb, frames[0].K, 1.0), other)


def test_memory_resets_on_backward_stamps_gaps_and_request(synthetic_root: Path, model: VideoPose) -> None:
    classes = load_classes(synthetic_root)
    frame = _frames(synthetic_root, classes)[0]
    engine = PoseEstimator(model, classes, EngineConfig(max_gap_s=0.5))

    def run(stamp: float) -> set[int]:
        return {p.track_id for p in engine.step(EngineFrame(frame.rgb, frame.K, stamp, frame.camera_pose,
                                                            _external(frame, classes)))}

    base = run(0.0)
    assert run(0.1) == base
    assert run(0.05) == base and engine.stats.resets["stamp backwards"] == 1  # ids restart from 1 after a reset
    assert engine.memory.state(sorted(base), torch.zeros(len(base), 4), torch.eye(4), engine.memory_shape) is not None
    run(2.0)
    assert engine.stats.resets["time gap"] == 1
    engine.reset()
    assert engine.stats.resets["requested"] == 1 and engine.memory.tracks == {}


def test_unknown_classes_are_skipped_and_counted_and_missing_odometry_warns_once(
        synthetic_root: Path, model: VideoPose, caplog: pytest.LogCaptureFixture) -> None:
    classes = load_classes(synthetic_root)
    frame = _frames(synthetic_root, classes)[0]
    engine = PoseEstimator(model, classes)
    boxes = [*_external(frame, classes), ExternalBox("999_unicorn", np.array([1.0, 1.0, 20.0, 20.0]))]
    with caplog.at_level(logging.WARNING, logger="videopose_ros.inference.engine"):
        for i in range(3):
            poses = engine.step(EngineFrame(frame.rgb, frame.K, i / 30, None, boxes))
    assert len(poses) == len(frame.class_ids)
    assert engine.stats.unknown_classes == {"999_unicorn": 3} and engine.stats.without_odometry == 3
    assert sum("no camera pose" in r.message for r in caplog.records) == 1


def test_bad_images_are_refused_with_a_clear_error(synthetic_root: Path, model: VideoPose) -> None:
    engine = PoseEstimator(model, load_classes(synthetic_root))
    with pytest.raises(ValueError, match="H x W x 3 uint8"):
        engine.step(EngineFrame(np.zeros((10, 10), dtype=np.uint8), np.eye(3), 0.0))
    with pytest.raises(ValueError, match="H x W x 3 uint8"):
        engine.step(EngineFrame(np.zeros((10, 10, 3), dtype=np.float32), np.eye(3), 0.0))


def test_from_checkpoint_and_label_head_proposals(synthetic_root: Path, model: VideoPose, tmp_path: Path) -> None:
    classes = load_classes(synthetic_root)
    save_checkpoint(tmp_path / "tiny.pt", model, classes)
    engine = PoseEstimator.from_checkpoint(tmp_path / "tiny.pt")
    frame = _frames(synthetic_root, classes)[0]
    poses = engine.step(EngineFrame(frame.rgb, frame.K, 0.0, frame.camera_pose))  # no boxes: proposals
    assert engine.last_labels is not None and engine.last_labels.shape == (96, 128)
    assert all(p.class_name == classes[p.class_id - 1] for p in poses)
