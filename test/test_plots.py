"""Training-curve and accuracy-threshold pictures: they are written, readable, and built from the
right numbers; a damaged log is refused with its line number."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from videopose_ros.metrics import ResultsTable
from videopose_ros.plots import accuracy_curve, plot_accuracy_curves, read_log, trained_terms

TERMS = ("loss", "depth", "label", "pose", "reg", "inner_prod")


def _write_log(path: Path, steps: int = 60) -> None:
    lines = []
    for step in range(1, steps + 1):
        lines.append({"kind": "step", "epoch": step // 20, "step": step, **{t: 1.0 / step for t in TERMS}})
        if step % 20 == 0:
            lines.append({"kind": "val", "epoch": step // 20, "step": step, "ALL ADD": step / 2, "ALL ADD-S": step})
    path.write_text("".join(json.dumps(r) + "\n" for r in lines))


def test_plot_log_command_draws_a_picture(tmp_path: Path) -> None:
    for run in ("temporal", "single"):
        (tmp_path / run).mkdir()
        _write_log(tmp_path / run / "log.jsonl")
    out = tmp_path / "curves.png"
    done = subprocess.run([sys.executable, "-m", "videopose_ros.cli", "plot-log", str(tmp_path / "temporal/log.jsonl"),
                           str(tmp_path / "single/log.jsonl"), "--out", str(out), "--window", "5"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    image = cv2.imread(str(out))
    assert image is not None and image.shape[0] > 400 and image.std() > 5


def test_terms_weighted_zero_in_every_run_get_no_panel() -> None:
    crop_stage = [{"kind": "step", "step": 1, "loss": 0.5, "depth": 0.0, "label": 0.0, "pose": 0.2},
                  {"kind": "val", "step": 1, "depth": 3.0}]  # a validation record is no training term
    joint = [{"kind": "step", "step": 1, "loss": 0.9, "depth": 0.0, "label": 0.3}]
    assert trained_terms([crop_stage]) == ["loss", "pose"]
    assert trained_terms([crop_stage, joint]) == ["loss", "label", "pose"]


def test_damaged_log_line_is_named(tmp_path: Path) -> None:
    log = tmp_path / "log.jsonl"
    log.write_text('{"kind": "step", "step": 1}\n{"kind": "st\n')
    with pytest.raises(ValueError, match=r"log\.jsonl:2"):
        read_log(log)


def test_accuracy_curve_counts_errors_at_or_below_each_threshold() -> None:
    errors = [0.005, 0.02, 0.02, 0.09, math.inf]
    thresholds = np.array([0.0, 0.005, 0.019, 0.02, 0.1])
    np.testing.assert_allclose(accuracy_curve(errors, thresholds), [0, 20, 20, 60, 80])


def test_accuracy_pictures_are_written_per_class_and_for_all(tmp_path: Path) -> None:
    table = ResultsTable(["002_master_chef_can", "003_cracker_box"])
    for error in np.linspace(0.0, 0.08, 30):
        table.add_result("002_master_chef_can", error, error / 2)
        table.add_result("003_cracker_box", error * 1.5, error)
    table.add_miss("003_cracker_box")
    written = plot_accuracy_curves({"model": table}, tmp_path)
    assert [p.name for p in written] == ["accuracy_ALL.png", "accuracy_per_class.png"]
    assert all(cv2.imread(str(p)) is not None for p in written)
