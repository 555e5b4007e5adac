"""Bags: what ``videopose convert`` writes, read back by the independent ``mcap`` reader and by
rclpy; failures that leave no bag behind; replay that agrees with ``videopose eval``; baseline
regressions."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from bags import topics
from bags.convert import convert_dataset, convert_sequence
from bags.reader import BagError, read_frames
from bags.replay import regressions, replay
from videopose_ros.data.ycb_video import list_frames, load_classes, load_frame, load_model_points, read_image_set
from videopose_ros.evaluate import evaluate_dataset
from videopose_ros.inference.engine import PoseEstimator
from videopose_ros.inference.frames import EngineConfig
from videopose_ros.model import ModelConfig, VideoPose
from videopose_ros.model.checkpoint import load_checkpoint, save_checkpoint

TINY = ModelConfig(input_height=96, input_width=128, width=0.125, embed_channels=8, decoder_channels=8,
                   memory_channels=8, fused_channels=16, head_width=32)


@pytest.fixture(scope="module")
def bags_dir(synthetic_root: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("bags")
    report = convert_dataset(synthetic_root, out, jobs=2, show_progress=False)
    assert not report.failed and len(report.written) == 2
    return out


@pytest.fixture(scope="module")
def tiny_checkpoint(synthetic_root: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    torch.manual_seed(0)
    model = VideoPose(TINY)
    torch.nn.init.normal_(model.heads.rot_out.weight, std=0.3)
    path = tmp_path_factory.mktemp("ckpt") / "tiny.pt"
    save_checkpoint(path, model, load_classes(synthetic_root))
    return path


def _decoded(mcap_file: Path) -> dict[str, list]:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out: dict[str, list] = {}
    with mcap_file.open("rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            out.setdefault(channel.topic, []).append((schema.name, message.log_time, message.data, decoded))
    return out


def test_independent_mcap_reader_sees_the_dataset(synthetic_root: Path, bags_dir: Path) -> None:
    from geometry_msgs.msg import PoseArray  # noqa: F401 - rclpy's message packages are importable
    from rclpy.serialization import deserialize_message
    from vision_msgs.msg import Detection3DArray

    classes = load_classes(synthetic_root)
    frame_ids = list_frames(synthetic_root, "0000")
    messages = _decoded(bags_dir / "0000" / "0000.mcap")
    assert set(messages) == set(topics.TYPES)
    for topic, msgtype in topics.TYPES.items():
        assert {m[0] for m in messages[topic]} == {msgtype}, topic
        assert len(messages[topic]) == len(frame_ids), topic
    for index, frame_id in enumerate(frame_ids):
        frame = load_frame(synthetic_root, frame_id, classes)
        stamp = round(int(frame_id.split("/")[1]) * 1e9 / 30.0)
        image = messages[topics.COLOR][index][3]
        assert messages[topics.COLOR][index][1] == stamp
        assert image.header.stamp.sec * 10**9 + image.header.stamp.nanosec == stamp
        assert image.encoding == "rgb8"
        np.testing.assert_array_equal(np.frombuffer(bytes(image.data), np.uint8).reshape(frame.rgb.shape), frame.rgb)
        info = messages[topics.CAMERA_INFO][index][3]
        np.testing.assert_array_equal(np.array(info.k).reshape(3, 3), frame.K)
        depth = messages[topics.DEPTH][index][3]
        mm = np.frombuffer(bytes(depth.data), "<u2").reshape(frame.depth.shape)
        assert depth.encoding == "16UC1"
        np.testing.assert_allclose(mm / 1000.0, frame.depth, atol=5e-4)  # millimetres, rounded
        odom = messages[topics.ODOM][index][3].pose.pose
        q = [odom.orientation.w, odom.orientation.x, odom.orientation.y, odom.orientation.z]
        from scipy.spatial.transform import Rotation

        world_from_camera = np.eye(4)
        world_from_camera[:3, :3] = Rotation.from_quat(q, scalar_first=True).as_matrix()
        world_from_camera[:3, 3] = [odom.position.x, odom.position.y, odom.position.z]
        np.testing.assert_allclose(np.linalg.inv(world_from_camera), frame.camera_pose, atol=1e-9)
        _, _, raw, gt = messages[topics.GT_OBJECTS][index]
        assert [d.results[0].hypothesis.class_id for d in gt.detections] == [classes[c - 1] for c in frame.class_ids]
        for det, pose in zip(gt.detections, frame.poses, strict=True):
            p = det.results[0].pose.pose
            R = Rotation.from_quat([p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w]).as_matrix()
            np.testing.assert_allclose(R, pose[:3, :3], atol=1e-9)
            np.testing.assert_allclose([p.position.x, p.position.y, p.position.z], pose[:3, 3], atol=1e-12)
        again = deserialize_message(bytes(raw), Detection3DArray)  # rclpy reads the same bytes
        assert [d.id for d in again.detections] == [d.id for d in gt.detections]
        boxes = messages[topics.GT_BOXES][index][3]
        centre = boxes.detections[0].bbox.center.position
        x1, y1, x2, y2 = frame.boxes[0]
        assert (centre.x, centre.y) == (pytest.approx((x1 + x2) / 2), pytest.approx((y1 + y2) / 2))
        assert boxes.detections[0].bbox.size_x == pytest.approx(x2 - x1 + 1)


def test_step_keeps_real_time_gaps_and_no_compression_works(synthetic_root: Path, tmp_path: Path) -> None:
    convert_sequence(synthetic_root, "0000", tmp_path, step=2, rate_hz=10.0, compression="none")
    stamps = [m[1] for m in _decoded(tmp_path / "0000" / "0000.mcap")[topics.COLOR]]
    assert np.allclose(np.diff(stamps), 0.2e9) and stamps[0] == 0.1e9


def test_an_unreadable_frame_fails_its_sequence_and_leaves_no_bag(synthetic_root: Path, tmp_path: Path) -> None:
    root = tmp_path / "data"
    shutil.copytree(synthetic_root, root)
    broken = root / "data" / "0001" / "000003-color.png"
    broken.write_bytes(b"garbage")
    out = tmp_path / "bags"
    done = subprocess.run([sys.executable, "-m", "videopose_ros.cli", "convert", str(root), str(out), "--jobs", "2",
                           "--quiet"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 2
    assert "sequence 0001" in done.stderr and "000003-color.png" in done.stderr
    assert sorted(p.name for p in out.iterdir()) == ["0000"]  # no partial bag, the good one is complete
    assert len(list(read_frames(out / "0000"))) == len(list_frames(root, "0000"))


def test_replay_gives_the_table_of_eval_on_the_same_sequence(synthetic_root: Path, bags_dir: Path,
                                                            tiny_checkpoint: Path) -> None:
    """The same engine stages give the same table from the bag and from the dataset: exactly for the
    network and fusion, class by class; with depth, the ALL row within 1 AUC point and the median
    translation within 3 mm, since the bag stores depth in whole millimetres (REP 118's 16UC1) and
    the dataset in tenths of a millimetre."""
    val = sorted({f.split("/")[0] for f in read_image_set(synthetic_root, "val")})
    assert val == ["0001"]  # the split covers all frames of this sequence
    model, classes, _ = load_checkpoint(tiny_checkpoint)
    points = {name: load_model_points(synthetic_root, name) for name in classes}
    for boxes, depth, fusion, tolerance in (("gt", False, "none", 1e-6), ("predicted", False, "none", 1e-6),
                                            ("gt", False, "static", 1e-6), ("gt", True, "static", 1.0)):
        engine = PoseEstimator.from_checkpoint(tiny_checkpoint, config=EngineConfig(use_depth=depth, fusion=fusion),
                                               model_points=points)
        replayed = replay([bags_dir / "0001" / "0001.mcap"], engine, boxes=boxes, progress=False)
        evaluated = evaluate_dataset(model, classes, synthetic_root, split="val", boxes=boxes, progress=False,
                                     use_depth=depth, fusion=fusion).to_dict()
        rows = {"ALL": evaluated["ALL"]} if depth else evaluated["classes"]
        for name, row in rows.items():
            got = replayed["ALL"] if name == "ALL" else replayed["classes"][name]
            for column in ("ADD", "ADD-S", "ADD(-S)", "<2cm", "count"):
                assert got[column] == pytest.approx(row[column], abs=tolerance), (boxes, depth, fusion, name)
        if depth:
            assert abs(replayed["translation_median_cm"] - evaluated["translation_median_cm"]) < 0.3
        assert replayed["ALL"]["count"] > 0 and 0 < replayed["engine_share"] <= 1


def test_regressions_name_what_fell(tmp_path: Path) -> None:
    row = {"ADD": 30.0, "ADD-S": 60.0, "ADD(-S)": 40.0, "<2cm": 5.0, "count": 10}
    baseline = {"classes": {"003_cracker_box": row, "011_banana": row}, "ALL": row}
    report = json.loads(json.dumps(baseline))
    report["classes"]["011_banana"]["ADD-S"] = 58.5
    assert regressions(report, baseline, 2.0) == []
    assert regressions(report, baseline, 1.0) == ["class 011_banana ADD-S: 58.50 < baseline 60.00 - 1.0"]
    del report["classes"]["003_cracker_box"]
    assert "class 003_cracker_box: in the baseline (10 objects), missing now" in regressions(report, baseline, 5.0)


def test_replay_command_exits_non_zero_on_a_regression_and_on_a_corrupt_bag(bags_dir: Path, tiny_checkpoint: Path,
                                                                            tmp_path: Path) -> None:
    report = tmp_path / "report.json"
    base = [sys.executable, "-m", "videopose_ros.cli", "replay", str(bags_dir / "0001"), "--checkpoint",
            str(tiny_checkpoint), "--quiet"]
    done = subprocess.run([*base, "--report", str(report)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "| ALL |" in done.stdout and "frames/s" in done.stdout
    better = json.loads(report.read_text())
    better["ALL"]["ADD-S"] += 5.0
    (tmp_path / "better.json").write_text(json.dumps(better))
    done = subprocess.run([*base, "--baseline", str(tmp_path / "better.json"), "--tolerance", "1"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 1 and "regression: ALL ADD-S" in done.stderr
    same = subprocess.run([*base, "--baseline", str(report)], capture_output=True, text=True, timeout=300)
    assert same.returncode == 0 and "no AUC fell" in same.stdout
    corrupt = tmp_path / "corrupt.mcap"
    corrupt.write_bytes((bags_dir / "0001" / "0001.mcap").read_bytes()[:5000])
    bad = subprocess.run([*base[:4], str(corrupt), *base[5:]], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "corrupt.mcap" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1


def test_a_missing_bag_or_one_without_camera_info_is_refused(synthetic_root: Path, tmp_path: Path) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer

    from msg_adapters.sensors import rgb_to_image
    from msg_adapters.types import header
    from msg_adapters.typestore import bag_types, bag_typestore

    with pytest.raises(BagError, match="no such bag"):
        list(read_frames(tmp_path / "nothing"))
    store, types = bag_typestore(), bag_types()
    with Writer(tmp_path / "images_only", version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection(topics.COLOR, "sensor_msgs/msg/Image", typestore=store)
        msg = rgb_to_image(types, np.zeros((4, 4, 3), dtype=np.uint8), header(types, 1, "cam"))
        writer.write(connection, 1, store.serialize_cdr(msg, "sensor_msgs/msg/Image"))
    with pytest.raises(BagError, match="needs /camera/color/image_raw and /camera/color/camera_info"):
        list(read_frames(tmp_path / "images_only"))
