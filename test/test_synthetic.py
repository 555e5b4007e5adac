"""The synthetic generator: exact geometry, YCB-Video's format facts, determinism, the CLI."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from videopose_ros.data import synthetic
from videopose_ros.data import ycb_video as ycb
from videopose_ros.data.shapes import CLASS_SHAPES, YCB_CLASSES
from videopose_ros.data.synthetic import SynthConfig, SyntheticSequence, generate_dataset, scaled_intrinsics

from .conftest import SMALL


def _frames(root: Path) -> list[str]:
    return [f for s in ycb.list_sequences(root) for f in ycb.list_frames(root, s)]


def test_layout_is_ycb_videos(synthetic_root: Path) -> None:
    assert ycb.load_classes(synthetic_root) == list(YCB_CLASSES)
    assert ycb.list_sequences(synthetic_root) == ["0000", "0001"]
    frames = ycb.list_frames(synthetic_root, "0000")
    assert frames[0] == "0000/000001" and len(frames) == SMALL.frames
    for suffix in ycb.FRAME_FILES:
        assert ycb.frame_path(synthetic_root, "0001/000006", suffix).is_file()
    for name in YCB_CLASSES:
        assert ycb.load_model_points(synthetic_root, name).shape[1] == 3
    train, val = ycb.read_image_set(synthetic_root, "train"), ycb.read_image_set(synthetic_root, "val")
    keyframes = ycb.read_image_set(synthetic_root, "keyframe")
    assert {f.split("/")[0] for f in train} == {"0000"} and {f.split("/")[0] for f in val} == {"0001"}
    assert set(keyframes) <= set(val) and keyframes == ["0001/000005"]
    every_frame = [f for s in ycb.list_sequences(synthetic_root) for f in ycb.list_frames(synthetic_root, s)]
    assert ycb.read_image_set(synthetic_root, "all") == every_frame


def test_meta_fields_match_ycb_video(synthetic_root: Path) -> None:
    import scipy.io

    mat = scipy.io.loadmat(ycb.frame_path(synthetic_root, "0000/000001", "meta.mat"))
    n = mat["cls_indexes"].size
    assert {"poses", "cls_indexes", "intrinsic_matrix", "factor_depth", "center", "rotation_translation_matrix"} <= set(
        mat
    )
    assert mat["poses"].shape == ((3, 4) if n == 1 else (3, 4, n))
    assert mat["factor_depth"].shape == (1, 1) and mat["factor_depth"][0, 0] == 10000
    assert mat["center"].shape == (n, 2) and mat["rotation_translation_matrix"].shape == (3, 4)


def test_intrinsics_are_ycb_videos_scaled() -> None:
    np.testing.assert_allclose(
        scaled_intrinsics(640, 480), [[1066.778, 0, 312.9869], [0, 1067.487, 241.3109], [0, 0, 1]]
    )
    K = scaled_intrinsics(320, 240)
    assert K[0, 0] == pytest.approx(1066.778 / 2) and K[0, 2] == pytest.approx((312.9869 + 0.5) / 2 - 0.5)


def test_depth_at_label_pixels_lies_on_the_object_surface(synthetic_root: Path) -> None:
    """Back-project the depth of each object's pixels, move them into the object frame with the
    ground-truth pose: they must lie within 1 mm of a dense sampling of that object's surface."""
    classes = ycb.load_classes(synthetic_root)
    checked = 0
    for frame_id in ("0000/000001", "0001/000004"):
        frame = ycb.load_frame(synthetic_root, frame_id, classes)
        K = frame.K
        for cid, pose in zip(frame.class_ids, frame.poses, strict=True):
            rows, cols = np.nonzero(frame.label == cid)
            z = frame.depth[rows, cols].astype(np.float64)
            assert np.all(z > 0)
            cam = np.column_stack([(cols - K[0, 2]) / K[0, 0] * z, (rows - K[1, 2]) / K[1, 1] * z, z])
            R, t = pose[:3, :3], pose[:3, 3]
            in_object = (cam - t) @ R  # R^T (x - t)
            shape = CLASS_SHAPES[classes[cid - 1]]
            dense = shape.sample_surface(int(shape.surface_area() * 4e6), np.random.default_rng(0))
            distance, _ = cKDTree(dense).query(in_object)
            assert distance.max() < 1e-3, (frame_id, classes[cid - 1], distance.max())
            checked += 1
    assert checked >= 6


def test_center_is_the_projection_of_the_object_origin(synthetic_root: Path) -> None:
    for frame_id in _frames(synthetic_root)[:4]:
        frame = ycb.load_frame(synthetic_root, frame_id)
        t = frame.poses[:, :3, 3]
        uvw = t @ frame.K.T
        np.testing.assert_allclose(frame.centers, uvw[:, :2] / uvw[:, 2:], atol=1e-9)


def test_boxes_are_the_label_extents(synthetic_root: Path) -> None:
    classes = ycb.load_classes(synthetic_root)
    for frame_id in _frames(synthetic_root):
        frame = ycb.load_frame(synthetic_root, frame_id, classes)
        present = set(np.unique(frame.label)) - {0}
        assert present == set(frame.class_ids.tolist())
        for cid, box in zip(frame.class_ids, frame.boxes, strict=True):
            rows, cols = np.nonzero(frame.label == cid)
            np.testing.assert_array_equal(box, [cols.min(), rows.min(), cols.max(), rows.max()])


def test_static_scene_poses_follow_the_camera_motion(synthetic_root: Path) -> None:
    a = ycb.load_frame(synthetic_root, "0000/000001")
    b = ycb.load_frame(synthetic_root, "0000/000006")
    motion = b.camera_pose @ np.linalg.inv(a.camera_pose)
    pose_a = dict(zip(a.class_ids.tolist(), a.poses, strict=True))
    common = [(cid, pose) for cid, pose in zip(b.class_ids.tolist(), b.poses, strict=True) if cid in pose_a]
    assert common
    for cid, pose_b in common:
        np.testing.assert_allclose(pose_b, motion @ pose_a[cid], atol=1e-9)


def test_scenes_have_three_to_eight_objects_and_some_occlusion(tmp_path: Path) -> None:
    for index in range(6):
        sequence = SyntheticSequence(SynthConfig(seed=11, width=160, height=120), index)
        assert 3 <= len(sequence.objects) <= 8
        assert len({o.class_id for o in sequence.objects}) == len(sequence.objects)
    config = SynthConfig(sequences=3, frames=4, seed=2, width=320, height=240)
    summary = generate_dataset(tmp_path, config, progress=False, workers=1)
    assert 3 <= summary.objects_per_frame[1] <= summary.objects_per_frame[2] <= 8
    assert 0.0 < summary.occluded_share < 0.8
    assert 0.3 < summary.camera_distance[0] < summary.camera_distance[1] < 2.5


def _digest(root: Path) -> str:
    h = hashlib.sha256()
    for path in sorted(root.rglob("*")):
        if path.is_file():
            h.update(path.relative_to(root).as_posix().encode())
            h.update(path.read_bytes())
    return h.hexdigest()


def test_deterministic_for_a_seed_and_across_worker_counts(tmp_path: Path) -> None:
    config = SynthConfig(sequences=2, frames=3, seed=5, width=160, height=120)
    generate_dataset(tmp_path / "a", config, progress=False, workers=1)
    generate_dataset(tmp_path / "b", config, progress=False, workers=2)
    generate_dataset(tmp_path / "c", SynthConfig(sequences=2, frames=3, seed=6, width=160, height=120),
                     progress=False, workers=1)
    assert _digest(tmp_path / "a") == _digest(tmp_path / "b")
    assert _digest(tmp_path / "a") != _digest(tmp_path / "c")


def test_a_stopped_generation_leaves_no_dataset_and_the_next_one_is_whole(tmp_path: Path,
                                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    config = SynthConfig(sequences=2, frames=10, seed=5, width=160, height=120)  # 4 chunks of up to 8 frames
    render, rendered = synthetic._render_chunk, []

    def stopped_after_two_chunks(task: tuple) -> synthetic._ChunkStats:
        if len(rendered) == 2:
            raise KeyboardInterrupt
        rendered.append(task)
        return render(task)

    monkeypatch.setattr(synthetic, "_render_chunk", stopped_after_two_chunks)
    with pytest.raises(KeyboardInterrupt):
        generate_dataset(tmp_path / "set", config, progress=False, workers=1)
    assert not (tmp_path / "set").exists()
    assert len(_frames(tmp_path / "set.partial")) == 10  # its first two chunks: sequence 0000, 8 + 2 frames

    monkeypatch.setattr(synthetic, "_render_chunk", render)
    generate_dataset(tmp_path / "set", config, progress=False, workers=1)
    generate_dataset(tmp_path / "direct", config, progress=False, workers=1)
    assert not (tmp_path / "set.partial").exists()
    assert _digest(tmp_path / "set") == _digest(tmp_path / "direct")
    assert len(ycb.read_image_set(tmp_path / "set", "all")) == len(_frames(tmp_path / "set")) == 20


def test_cli_synth_refuses_a_folder_that_holds_something(tmp_path: Path) -> None:
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "mine.txt").write_text("keep")
    out = subprocess.run(
        [sys.executable, "-m", "videopose_ros.cli", "synth", str(tmp_path / "d"), "--sequences", "1", "--frames", "2",
         "--width", "160", "--height", "120", "--quiet"],
        capture_output=True, text=True,
    )
    assert out.returncode != 0
    assert len(out.stderr.strip().splitlines()) == 1 and "already exists and is not empty" in out.stderr
    assert [p.name for p in (tmp_path / "d").iterdir()] == ["mine.txt"]
    assert not (tmp_path / "d.partial").exists()


def test_camera_moves_smoothly_with_a_faster_burst() -> None:
    sequence = SyntheticSequence(SynthConfig(frames=200, seed=3), 0)
    centres = np.array([-sequence.camera_pose(f)[:3, :3].T @ sequence.camera_pose(f)[:3, 3] for f in range(200)])
    steps = np.linalg.norm(np.diff(centres, axis=0), axis=1)
    assert steps.max() < 0.05  # no jumps: under 5 cm per frame
    assert steps.max() > 2.0 * np.median(steps)  # but a faster sweep somewhere


def test_cli_synth_prints_the_summary(tmp_path: Path) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "videopose_ros.cli", "synth", str(tmp_path / "d"), "--sequences", "1", "--frames", "2",
         "--width", "160", "--height", "120", "--quiet"],
        capture_output=True, text=True, check=True,
    )
    assert "objects per frame" in out.stdout and "occluded object pixels" in out.stdout
    assert "camera-object distance" in out.stdout and "frames/s" in out.stdout


def test_cli_rejects_bad_arguments_with_one_line(tmp_path: Path) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "videopose_ros.cli", "synth", str(tmp_path / "d"), "--frames", "0"],
        capture_output=True, text=True,
    )
    assert out.returncode != 0 and "must be at least 1" in out.stderr


def test_cli_preview_writes_a_picture_and_names_a_missing_dataset(synthetic_root: Path, tmp_path: Path) -> None:
    import cv2

    out = tmp_path / "preview.png"
    subprocess.run([sys.executable, "-m", "videopose_ros.cli", "preview", str(synthetic_root), "--sequence", "0001",
                    "--frames", "1", "6", "--out", str(out)], capture_output=True, text=True, check=True)
    image = cv2.imread(str(out))
    assert image is not None and image.shape[0] > 200 and image.shape[1] > 600
    missing = subprocess.run([sys.executable, "-m", "videopose_ros.cli", "preview", str(tmp_path / "nowhere")],
                             capture_output=True, text=True)
    assert missing.returncode == 2
    lines = missing.stderr.strip().splitlines()
    assert len(lines) == 1 and "nowhere" in lines[0] and lines[0].startswith("videopose preview: error:")
