"""The YCB-Video reader: it gives back exactly what the generator wrote, and names bad files."""

from __future__ import annotations

import re
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from videopose_ros.data import ycb_video as ycb
from videopose_ros.data.synthetic import FACTOR_DEPTH, SyntheticSequence, write_frame

from .conftest import SMALL


@pytest.mark.parametrize(("sequence", "frame"), [(0, 0), (1, 5)])
def test_reader_returns_exactly_what_the_generator_wrote(synthetic_root: Path, sequence: int, frame: int) -> None:
    written = SyntheticSequence(SMALL, sequence).frame(frame)
    read = ycb.load_frame(synthetic_root, f"{sequence:04d}/{frame + 1:06d}")
    np.testing.assert_array_equal(read.rgb, written.rgb)
    np.testing.assert_array_equal(read.label, written.label)
    np.testing.assert_array_equal(read.depth, written.depth_raw.astype(np.float32) / np.float32(FACTOR_DEPTH))
    np.testing.assert_array_equal(read.class_ids, written.class_ids)
    np.testing.assert_array_equal(read.poses, written.poses)
    np.testing.assert_array_equal(read.K, written.K)
    np.testing.assert_array_equal(read.camera_pose, written.camera_pose)
    np.testing.assert_array_equal(read.centers, written.centers)
    np.testing.assert_array_equal(read.boxes, written.boxes)
    assert read.factor_depth == FACTOR_DEPTH
    assert read.rgb.dtype == np.uint8 and read.depth.dtype == np.float32 and read.label.dtype == np.uint8


def _copy(root: Path, tmp_path: Path) -> Path:
    target = tmp_path / "ycb"
    shutil.copytree(root, target)
    return target


def test_single_object_meta_is_stored_and_read_as_3x4(synthetic_root: Path, tmp_path: Path) -> None:
    import scipy.io

    root = _copy(synthetic_root, tmp_path)
    full = SyntheticSequence(SMALL, 0).frame(0)
    one = replace(full, class_ids=full.class_ids[:1], poses=full.poses[:1], centers=full.centers[:1],
                  boxes=full.boxes[:1])
    write_frame(root, "0000", 1, one)
    assert scipy.io.loadmat(ycb.frame_path(root, "0000/000001", "meta.mat"))["poses"].shape == (3, 4)
    read = ycb.load_frame(root, "0000/000001")
    assert read.poses.shape == (1, 4, 4)
    np.testing.assert_array_equal(read.poses[0], full.poses[0])
    np.testing.assert_array_equal(read.boxes[0], full.boxes[0])


def test_missing_file_is_named(synthetic_root: Path, tmp_path: Path) -> None:
    root = _copy(synthetic_root, tmp_path)
    path = ycb.frame_path(root, "0000/000002", "depth.png")
    path.unlink()
    with pytest.raises(ycb.DatasetError, match=re.escape(f"{path}: no such file")):
        ycb.load_frame(root, "0000/000002")


@pytest.mark.parametrize("suffix", ["meta.mat", "color.png", "label.png"])
def test_corrupt_file_is_named(synthetic_root: Path, tmp_path: Path, suffix: str) -> None:
    root = _copy(synthetic_root, tmp_path)
    path = ycb.frame_path(root, "0000/000003", suffix)
    path.write_bytes(b"\x89PNG not really" + bytes(range(40)))
    with pytest.raises(ycb.DatasetError, match=re.escape(str(path))):
        ycb.load_frame(root, "0000/000003")


def test_meta_without_a_field_names_the_field(synthetic_root: Path, tmp_path: Path) -> None:
    import scipy.io

    root = _copy(synthetic_root, tmp_path)
    path = ycb.frame_path(root, "0000/000001", "meta.mat")
    mat = {k: v for k, v in scipy.io.loadmat(path).items() if not k.startswith("__") and k != "intrinsic_matrix"}
    scipy.io.savemat(path, mat)
    with pytest.raises(ycb.DatasetError, match="missing field 'intrinsic_matrix'"):
        ycb.load_meta(root, "0000/000001")


def test_poses_for_the_wrong_number_of_objects_are_rejected(synthetic_root: Path, tmp_path: Path) -> None:
    import scipy.io

    root = _copy(synthetic_root, tmp_path)
    path = ycb.frame_path(root, "0000/000001", "meta.mat")
    mat = {k: v for k, v in scipy.io.loadmat(path).items() if not k.startswith("__")}
    mat["cls_indexes"] = np.vstack([mat["cls_indexes"], [[1.0]]])
    scipy.io.savemat(path, mat)
    with pytest.raises(ycb.DatasetError, match=re.escape(f"{path}: poses has shape")):
        ycb.load_meta(root, "0000/000001")


def test_bad_box_line_names_file_and_line(synthetic_root: Path, tmp_path: Path) -> None:
    root = _copy(synthetic_root, tmp_path)
    path = ycb.frame_path(root, "0000/000004", "box.txt")
    lines = path.read_text().splitlines()
    lines[1] = lines[1].rsplit(" ", 1)[0]  # drop y2
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ycb.DatasetError, match=re.escape(f"{path}:2: expected")):
        ycb.load_frame(root, "0000/000004")


def test_box_missing_for_a_listed_object(synthetic_root: Path, tmp_path: Path) -> None:
    root = _copy(synthetic_root, tmp_path)
    path = ycb.frame_path(root, "0000/000004", "box.txt")
    path.write_text("".join(line + "\n" for line in path.read_text().splitlines()[1:]))
    with pytest.raises(ycb.DatasetError, match=re.escape(f"{path}: no box for")):
        ycb.load_frame(root, "0000/000004")


def test_model_points_and_image_sets_errors(synthetic_root: Path, tmp_path: Path) -> None:
    root = _copy(synthetic_root, tmp_path)
    bad = root / "models" / "024_bowl" / "points.xyz"
    bad.write_text("0.1 0.2\n0.3 0.4\n")
    with pytest.raises(ycb.DatasetError, match=re.escape(str(bad))):
        ycb.load_model_points(root, "024_bowl")
    (root / "image_sets" / "train.txt").write_text("0000/000001\nnot-a-frame\n")
    with pytest.raises(ycb.DatasetError, match=r"train\.txt"):
        ycb.read_image_set(root, "train")
    with pytest.raises(ycb.DatasetError, match="no such folder"):
        ycb.list_sequences(tmp_path / "nowhere")
    (root / "classes.txt").unlink()
    with pytest.raises(ycb.DatasetError, match=r"classes\.txt: no such file"):
        ycb.load_classes(root)


def test_every_frame_set_lists_each_frame_once_in_order(synthetic_root: Path, tmp_path: Path) -> None:
    root = tmp_path / "ycb"
    shutil.copytree(synthetic_root, root)
    split = ycb.write_every_frame_set(root)
    expected = [f"{p.parent.name}/{p.name[:6]}" for p in sorted((root / "data").glob("*/*-meta.mat"))]
    assert ycb.read_image_set(root, split) == expected
    assert set(expected) == set(ycb.read_image_set(root, "train")) | set(ycb.read_image_set(root, "val"))
