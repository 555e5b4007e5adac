"""``videopose eval``: scoring against known errors, the predicted-box path on a perfect
segmentation, the whole split run as video, scores by frame index, the position ablation and the
command line."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from videopose_ros.data.ycb_video import list_frames, load_classes, load_frame, load_model_points, read_image_set
from videopose_ros.evaluate import (
    EvalResult,
    GroundTruth,
    LabelIoU,
    age_bin,
    age_bin_names,
    check_age_edges,
    engine_frame,
    evaluate_dataset,
    evaluate_positions,
    gt_boxes,
    score_frame,
)
from videopose_ros.geometry import matrix_to_quat
from videopose_ros.inference.engine import PoseEstimator
from videopose_ros.inference.frames import DEFAULT_ROI_GROWTH, ObjectPose
from videopose_ros.metrics import SYMMETRIC_CLASSES, ResultsTable
from videopose_ros.model import ModelConfig, VideoPose
from videopose_ros.model.checkpoint import save_checkpoint

TINY_FULL_SIZE = ModelConfig(input_height=240, input_width=320, width=0.125, embed_channels=8, decoder_channels=8,
                             memory_channels=8, fused_channels=16, head_width=32)


@pytest.fixture(scope="module")
def tiny_model() -> VideoPose:
    torch.manual_seed(0)
    return VideoPose(TINY_FULL_SIZE).eval()


def _estimates_from_truth(frame, shift: float = 0.0) -> list[ObjectPose]:
    boxes = gt_boxes(frame)
    return [ObjectPose(int(c), "", i, frame.poses[i][:3, :3], matrix_to_quat(frame.poses[i][:3, :3]),
                       frame.poses[i][:3, 3] + np.array([shift, 0.0, 0.0]), boxes[i], 1.0)
            for i, c in enumerate(frame.class_ids)]


def test_scores_follow_the_errors_they_are_given(synthetic_root: Path) -> None:
    classes = load_classes(synthetic_root)
    points = {c: load_model_points(synthetic_root, c) for c in classes}
    exact = EvalResult(ResultsTable(classes), LabelIoU())
    shifted = EvalResult(ResultsTable(classes), LabelIoU())
    for frame_id in read_image_set(synthetic_root, "train")[:3]:
        frame = load_frame(synthetic_root, frame_id, classes)
        truth = GroundTruth.of_frame(frame)
        score_frame(exact, truth, _estimates_from_truth(frame)[::-1], frame.label, frame.label, classes, points)
        score_frame(shifted, truth, _estimates_from_truth(frame, shift=0.01), None, None, classes, points)
    assert exact.table.summary()["ALL"]["ADD"] == pytest.approx(100.0)
    assert exact.label_iou.mean() == pytest.approx(100.0)
    row = shifted.table.summary()["ALL"]
    # n ADD errors of exactly 1 cm: VOCap steps to 1/n at 1 cm (the toolbox's first sorted point),
    # then to 1 up to 10 cm, so 100 * 10 * (0.01 / n + 0.09) = 90 + 10 / n
    n = row["count"]
    assert row["ADD"] == pytest.approx(90.0 + 10.0 / n, abs=1e-6)
    assert row["<2cm"] == 100.0 and row["ADD-S"] > row["ADD"] - 1e-9


def test_predicted_boxes_from_a_perfect_segmentation_find_the_true_boxes(synthetic_root: Path,
                                                                        tiny_model: VideoPose) -> None:
    classes = load_classes(synthetic_root)
    model = VideoPose(TINY_FULL_SIZE).eval()
    model.load_state_dict(tiny_model.state_dict())
    real_encode = model.encode
    truth: dict[str, np.ndarray] = {}

    def encode_with_true_labels(images: torch.Tensor):
        maps = real_encode(images)
        one_hot = torch.nn.functional.one_hot(torch.from_numpy(truth["label"]).long(), 22).permute(2, 0, 1)
        maps.label_logits = 10.0 * one_hot[None].float()
        return maps

    model.encode = encode_with_true_labels
    engine = PoseEstimator(model, classes)
    engine.config = dataclasses.replace(engine.config, min_area=1)
    checked = 0
    for frame_id in list_frames(synthetic_root, "0000"):
        frame = load_frame(synthetic_root, frame_id, classes)
        truth["label"] = frame.label
        estimates = engine.step(engine_frame(frame, classes, "predicted"))
        est_ids = np.array([e.class_id for e in estimates])
        assert sorted(est_ids) == sorted(np.unique(frame.label[frame.label > 0]))
        for g, class_id in enumerate(frame.class_ids):
            count, _ = cv2.connectedComponents((frame.label == class_id).astype(np.uint8), connectivity=8)
            if count == 2:  # one visible piece: its proposal is the box of box.txt, in pixel edges
                e = int(np.flatnonzero(est_ids == class_id)[0])
                np.testing.assert_allclose(estimates[e].box, gt_boxes(frame)[g])
                checked += 1
        assert all(np.isfinite(e.translation).all() for e in estimates)
    assert checked >= 10


def test_a_split_runs_as_video_and_every_true_object_is_counted(synthetic_root: Path, tiny_model: VideoPose) -> None:
    classes = load_classes(synthetic_root)
    result = evaluate_dataset(tiny_model, classes, synthetic_root, split="val", boxes="predicted", progress=False)
    scored = read_image_set(synthetic_root, "val")
    sequences = sorted({f.split("/")[0] for f in scored})
    assert result.frames_run == sum(len(list_frames(synthetic_root, s)) for s in sequences)
    expected: dict[str, int] = {}
    for frame_id in scored:
        for class_id in load_frame(synthetic_root, frame_id, classes).class_ids:
            expected[classes[class_id - 1]] = expected.get(classes[class_id - 1], 0) + 1
    report = result.to_dict()
    assert {c: r["count"] for c, r in report["classes"].items() if r["count"]} == expected
    assert report["ALL"]["count"] == sum(expected.values())
    assert 0.0 <= report["proposal_recall@0.5"] <= 100.0 and set(report) >= {"classes", "ALL", "label_mIoU"}


@given(st.lists(st.integers(1, 80), min_size=1, max_size=5, unique=True), st.integers(1, 100))
def test_a_frame_index_falls_in_the_bin_its_name_spans(edges: list[int], index: int) -> None:
    edges = sorted(edges)
    names = age_bin_names(check_age_edges(edges))
    assert len(names) == len(edges) + 1
    low, _, high = age_bin(index, edges).partition("-")
    assert int(low.rstrip("+")) <= index and (not high or index <= int(high))
    with pytest.raises(ValueError, match="increasing"):
        check_age_edges(edges[::-1] if len(edges) > 1 else [0])


def _view_with_image_sets(root: Path, target: Path, image_sets: dict[str, list[str]]) -> Path:
    """``root``'s files seen through links, with extra image sets beside its own."""
    (target / "image_sets").mkdir(parents=True)
    for entry in root.iterdir():
        if entry.name != "image_sets":
            (target / entry.name).symlink_to(entry.resolve())
    for entry in (root / "image_sets").iterdir():
        (target / "image_sets" / entry.name).symlink_to(entry.resolve())
    for name, frames in image_sets.items():
        (target / "image_sets" / f"{name}.txt").write_text("\n".join(frames) + "\n")
    return target


def test_scores_by_frame_index_are_those_of_a_split_of_the_same_frames(synthetic_root: Path, tiny_model: VideoPose,
                                                                        tmp_path: Path) -> None:
    classes = load_classes(synthetic_root)
    scored = read_image_set(synthetic_root, "val")
    index = {f: i for s in {f.split("/")[0] for f in scored} for i, f in enumerate(list_frames(synthetic_root, s), 1)}
    early, late = [f for f in scored if index[f] <= 2], [f for f in scored if index[f] > 2]
    assert early and late
    view = _view_with_image_sets(synthetic_root, tmp_path / "view", {"early": early, "late": late})
    by_age = evaluate_dataset(tiny_model, classes, view, split="val", progress=False, age_edges=[2]).to_dict()["by_age"]
    assert list(by_age) == ["1-2", "3+"]
    for name, split in (("1-2", "early"), ("3+", "late")):
        alone = evaluate_dataset(tiny_model, classes, view, split=split, progress=False).to_dict()["ALL"]
        assert by_age[name] == pytest.approx(alone)


def test_position_ablation_scores_each_key_frame_once_per_position(synthetic_root: Path,
                                                                  tiny_model: VideoPose) -> None:
    classes = load_classes(synthetic_root)
    by_position = evaluate_positions(tiny_model, classes, synthetic_root, [1, 3, 6], split="train", clip_length=6,
                                     progress=False)
    keys = [f for f in read_image_set(synthetic_root, "train") if int(f.split("/")[1]) >= 6]
    objects = sum(len(load_frame(synthetic_root, f, classes).class_ids) for f in keys)
    assert {p: row["ALL"]["count"] for p, row in by_position.items()} == {1: objects, 3: objects, 6: objects}
    with pytest.raises(ValueError, match="positions must lie"):
        evaluate_positions(tiny_model, classes, synthetic_root, [7], clip_length=6)


def test_single_frame_model_runs_the_same_path(synthetic_root: Path) -> None:
    torch.manual_seed(0)
    model = VideoPose(dataclasses.replace(TINY_FULL_SIZE, temporal="none")).eval()
    result = evaluate_dataset(model, load_classes(synthetic_root), synthetic_root, split="val", progress=False)
    assert result.table.summary()["ALL"]["count"] > 0


def test_eval_command_writes_the_table_and_refuses_a_bad_checkpoint(synthetic_root: Path, tiny_model: VideoPose,
                                                                    tmp_path: Path) -> None:
    checkpoint = tmp_path / "tiny.pt"
    save_checkpoint(checkpoint, tiny_model, load_classes(synthetic_root))
    out = tmp_path / "report" / "eval.json"
    command = [sys.executable, "-m", "videopose_ros.cli", "eval", "--data", str(synthetic_root), "--checkpoint",
               str(checkpoint), "--split", "val", "--json", str(out), "--plots", str(tmp_path / "plots"), "--quiet"]
    done = subprocess.run([*command, "--by-age", "3"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "| ALL |" in done.stdout and "label mIoU" in done.stdout and "| 1-3 |" in done.stdout
    report = json.loads(out.read_text())
    assert set(report["ALL"]) == {"ADD", "ADD-S", "ADD(-S)", "<2cm", "count"}
    assert sum(row["count"] for row in report["by_age"].values()) == report["ALL"]["count"]
    symmetric = {name for name, row in report["classes"].items() if row["count"] and name in SYMMETRIC_CLASSES}
    assert report["by_symmetry"]["symmetric"]["count"] == sum(report["classes"][n]["count"] for n in symmetric)
    assert sum(row["count"] for row in report["by_symmetry"].values()) == report["ALL"]["count"]
    for name in ("accuracy_ALL.png", "accuracy_per_class.png"):
        assert cv2.imread(str(tmp_path / "plots" / name)) is not None
    (tmp_path / "broken.pt").write_bytes(b"not a checkpoint")
    bad = subprocess.run([*command[:7], str(tmp_path / "broken.pt"), "--quiet"], capture_output=True, text=True,
                         timeout=120)
    assert bad.returncode == 2 and "broken.pt" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1
    assert report["roi_growth"] == DEFAULT_ROI_GROWTH
    wrong = subprocess.run([*command[:10], "--roi-growth", "1.5", "--quiet"], capture_output=True, text=True,
                           timeout=120)
    assert wrong.returncode == 2 and "roi_growth" in wrong.stderr and len(wrong.stderr.strip().splitlines()) == 1
    unordered = subprocess.run([*command[:10], "--by-age", "5", "3", "--quiet"], capture_output=True, text=True,
                               timeout=120)
    assert unordered.returncode == 2 and "increasing" in unordered.stderr
    assert len(unordered.stderr.strip().splitlines()) == 1
