"""scripts/shift_tz_gate.py --to-share: the gate shift that gives a target median share over a
validation split (stages AV and AX), found by secant steps in logit units, and written as a
checkpoint that differs from its source in the gate's bias alone."""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from videopose_ros.backends import open_backend
from videopose_ros.data.shapes import YCB_CLASSES
from videopose_ros.gate_shares import collect_gate_shares
from videopose_ros.model import ModelConfig, VideoPose
from videopose_ros.model.checkpoint import load_checkpoint, save_checkpoint

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "scripts" / "shift_tz_gate.py"
_spec = importlib.util.spec_from_file_location("shift_tz_gate", SCRIPT)
shift_tz_gate = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(shift_tz_gate)

TINY = ModelConfig(input_height=96, input_width=128, width=0.125, embed_channels=8, decoder_channels=8,
                   memory_channels=8, fused_channels=16, head_width=32, tz="box_scale", tz_prior=True,
                   num_classes=len(YCB_CLASSES))


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-x))


@settings(max_examples=40, deadline=None)
@given(target=st.floats(0.05, 0.97), slope=st.floats(0.3, 3.0), centre=st.floats(-4.0, 4.0),
       spread=st.floats(0.05, 2.0))
def test_the_shift_found_gives_the_target_median_share(target: float, slope: float, centre: float,
                                                       spread: float) -> None:
    # a population of ROIs whose logits move by slope * D: the median share is
    # sigmoid(median logit + slope * D), so the exact shift is (logit(target) - median logit) / slope
    logits = centre + spread * np.random.default_rng(0).standard_normal(301)
    calls: list[float] = []

    def median_share_at(by: float) -> float:
        calls.append(by)
        return float(np.median(_sigmoid(logits + slope * by)))

    by, share = shift_tz_gate.find_shift(median_share_at, target)
    assert len(calls) <= shift_tz_gate.TRIES + 1
    assert abs(share - target) <= shift_tz_gate.TOLERANCE
    assert share == pytest.approx(median_share_at(by))
    exact = (math.log(target / (1 - target)) - np.median(logits)) / slope
    # within the tolerance of the share, D is within tolerance / (slope * p (1 - p)) of the exact shift
    p = min(target, share)
    assert abs(by - exact) <= 2 * shift_tz_gate.TOLERANCE / (slope * p * (1 - p) * 0.5)


def test_a_share_that_no_shift_reaches_is_a_clear_error() -> None:
    calls: list[float] = []

    def stuck(by: float) -> float:
        calls.append(by)
        return 0.3

    with pytest.raises(shift_tz_gate.ShiftNotFoundError, match=r"within 6 tries .* 0\.88"):
        shift_tz_gate.find_shift(stuck, 0.88)
    assert len(calls) == shift_tz_gate.TRIES + 1


def test_the_script_writes_the_checkpoint_whose_median_share_is_the_target(tmp_path: Path,
                                                                           synthetic_root: Path) -> None:
    torch.manual_seed(0)
    model = VideoPose(TINY)
    save_checkpoint(tmp_path / "prior.pt", model, YCB_CLASSES)
    before = float(np.median(collect_gate_shares(open_backend(tmp_path / "prior.pt", "torch", "cpu", "float32", 1)[0],
                                                 list(YCB_CLASSES), synthetic_root)[0]))
    target = 0.6
    assert abs(before - target) > 0.1  # the untrained gate starts nearly shut (bias -3)
    done = subprocess.run([sys.executable, str(SCRIPT), str(tmp_path / "prior.pt"), str(tmp_path / "shifted.pt"),
                           "--to-share", str(target), "--data", str(synthetic_root)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "chosen D" in done.stdout
    backend, classes = open_backend(tmp_path / "shifted.pt", "torch", "cpu", "float32", 1)
    shares, _ = collect_gate_shares(backend, classes, synthetic_root)
    assert abs(float(np.median(shares)) - target) <= shift_tz_gate.TOLERANCE
    shifted, _, _ = load_checkpoint(tmp_path / "shifted.pt")
    for name, value in model.state_dict().items():  # nothing but the gate's bias changes
        if name != "heads.tz_gate.gate.bias":
            torch.testing.assert_close(shifted.state_dict()[name], value)


def test_a_target_share_without_a_dataset_is_refused(tmp_path: Path) -> None:
    save_checkpoint(tmp_path / "prior.pt", VideoPose(TINY), YCB_CLASSES)
    done = subprocess.run([sys.executable, str(SCRIPT), str(tmp_path / "prior.pt"), str(tmp_path / "x.pt"),
                           "--to-share", "0.9"], capture_output=True, text=True)
    assert done.returncode == 2 and "--to-share needs --data" in done.stderr
    assert not (tmp_path / "x.pt").exists()


def test_a_model_without_the_prior_has_no_shares(synthetic_root: Path, tmp_path: Path) -> None:
    save_checkpoint(tmp_path / "plain.pt", VideoPose(dataclasses.replace(TINY, tz_prior=False)), YCB_CLASSES)
    backend, classes = open_backend(tmp_path / "plain.pt", "torch", "cpu", "float32", 1)
    with pytest.raises(Exception, match="no Tz prior"):
        collect_gate_shares(backend, classes, synthetic_root)
