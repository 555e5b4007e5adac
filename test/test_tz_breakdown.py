"""scripts/tz_breakdown.py: the visible share of a box against the projected model, and the
what-if tables with the true Tz put in, on estimates whose only error is a known Tz scale."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from videopose_ros.data.ycb_video import load_classes, load_frame, load_model_points, read_image_set
from videopose_ros.evaluate import EvalResult, GroundTruth, LabelIoU, gt_boxes, score_frame
from videopose_ros.geometry import matrix_to_quat
from videopose_ros.inference.frames import ObjectPose
from videopose_ros.metrics import ResultsTable

REPO = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("tz_breakdown", REPO / "scripts" / "tz_breakdown.py")
tz_breakdown = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(tz_breakdown)

K = np.array([[500.0, 0.0, 320.0], [0.0, 400.0, 240.0], [0.0, 0.0, 1.0]])


def test_visible_share_is_the_side_ratio_to_the_projected_model() -> None:
    corners = np.array([[x, y, z] for x in (-0.05, 0.05) for y in (-0.03, 0.03) for z in (-0.02, 0.02)])
    pose = np.eye(4)
    pose[:3, 3] = (0.1, -0.05, 1.0)
    # u = 500 X / Z + 320 over X in 0.05 .. 0.15 and Z in 0.98 .. 1.02: smallest at X 0.05, Z 1.02,
    # largest at X 0.15, Z 0.98; v = 400 Y / Z + 240 over Y in -0.08 .. -0.02 likewise
    u = [500.0 * 0.05 / 1.02 + 320.0, 500.0 * 0.15 / 0.98 + 320.0]
    v = [400.0 * -0.08 / 0.98 + 240.0, 400.0 * -0.02 / 1.02 + 240.0]
    full = np.array([u[0], v[0], u[1], v[1]])
    assert tz_breakdown.visible_share(full, pose, corners, K) == pytest.approx(1.0)
    half_width = full.copy()
    half_width[2] = 0.5 * (full[0] + full[2])
    assert tz_breakdown.visible_share(half_width, pose, corners, K) == pytest.approx(np.sqrt(0.5))


def test_true_tz_in_every_bin_restores_a_pure_depth_error(synthetic_root: Path) -> None:
    classes = load_classes(synthetic_root)
    points = {c: load_model_points(synthetic_root, c) for c in classes}
    result = EvalResult(ResultsTable(classes), LabelIoU())
    scale = 1.04  # every estimate 4 % too far along its true ray
    for frame_id in read_image_set(synthetic_root, "train")[:6]:
        frame = load_frame(synthetic_root, frame_id, classes)
        boxes = gt_boxes(frame)
        estimates = [ObjectPose(int(c), "", i, frame.poses[i][:3, :3], matrix_to_quat(frame.poses[i][:3, :3]),
                                scale * frame.poses[i][:3, 3], boxes[i], 1.0) for i, c in enumerate(frame.class_ids)]
        score_frame(result, GroundTruth.of_frame(frame), estimates, None, None, classes, points)
    n = len(result.matched)
    assert n == result.table.summary()["ALL"]["count"] >= 6
    shares = np.where(np.arange(n) % 2 == 0, 0.5, 1.0)
    report = tz_breakdown.breakdown(result.matched, shares, classes, points)
    assert report["estimated"]["ADD"] == pytest.approx(result.table.summary()["ALL"]["ADD"])
    assert report["estimated"]["ADD-S"] < 100.0
    assert report["true_tz"] == {"ADD-S": pytest.approx(100.0), "ADD": pytest.approx(100.0)}
    assert [b["objects"] for b in report["bins"]] == [(n + 1) // 2, n // 2]
    tz_error = np.array([(scale - 1.0) * m.true_pose[2, 3] for m in result.matched])
    for b, chosen in zip(report["bins"], (shares == 0.5, shares == 1.0), strict=True):
        assert b["tz_median_cm"] == pytest.approx(100.0 * np.median(tz_error[chosen]))
        assert report["estimated"]["ADD-S"] < b["true_tz_here"]["ADD-S"] < 100.0
    markdown = tz_breakdown.markdown(report)
    assert f"{n} objects" in markdown and "| >= 0.97 |" in markdown


def test_full_view_objects_by_box_size_give_each_quartile_its_own_median() -> None:
    rng = np.random.default_rng(3)
    n = 40
    sides = rng.permutation(np.arange(20.0, 20.0 + 4 * n, 4.0))  # distinct box sides, shuffled
    scales = 1.0 + sides / 1000.0  # a relative Tz error that grows with the box
    shares = np.where(np.arange(n) % 5 == 0, 0.5, 1.0)  # every fifth object partly hidden: left out
    matched = []
    for side, scale in zip(sides, scales, strict=True):
        pose = np.eye(4)
        pose[:3, 3] = (0.0, 0.0, 0.8)
        matched.append(tz_breakdown.MatchedPose("0000", "x", np.eye(3), scale * pose[:3, 3], pose,
                                                np.array([10.0, 10.0, 10.0 + side, 10.0 + side])))
    bins = tz_breakdown.by_size(matched, shares)
    full = np.sort(sides[shares == 1.0])  # 32 objects: four quartiles of 8
    assert [b["objects"] for b in bins] == [8, 8, 8, 8]
    for b, chunk in zip(bins, np.split(full, 4), strict=True):
        assert b["side_px"][0] <= chunk[0] and chunk[-1] <= b["side_px"][1]
        assert b["log_tz_error_median_pct"] == pytest.approx(100.0 * np.median(np.log1p(chunk / 1000.0)))
    assert tz_breakdown.by_size(matched, np.zeros(n)) == []
