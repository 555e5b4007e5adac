"""scripts/tz_gate_shares.py: the summary of the gate's shares (quantiles, per-|log gap| medians)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("tz_gate_shares", REPO / "scripts" / "tz_gate_shares.py")
tz_gate_shares = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(tz_gate_shares)


def test_each_roi_falls_in_the_bin_of_its_absolute_gap() -> None:
    gaps = np.array([0.01, -0.01, 0.03, -0.3, 0.7, -2.0])
    shares = np.array([0.9, 0.8, 0.5, 0.2, 0.1, 0.3])
    report = tz_gate_shares.summary(shares, gaps)
    assert report["rois_with_prior"] == 6
    assert report["share_quantiles"]["0.5"] == pytest.approx(np.median(shares))
    bins = {tuple(b["abs_log_gap"]): (b["rois"], b["median_share"]) for b in report["by_gap"]}
    assert bins == {(0.0, 0.02): (2, pytest.approx(0.85)), (0.02, 0.05): (1, pytest.approx(0.5)),
                    (0.2, 0.5): (1, pytest.approx(0.2)), (0.5, np.inf): (2, pytest.approx(0.2))}
