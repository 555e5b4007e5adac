"""The fixed small synthetic sequence that the regression tests evaluate the shipped checkpoint
on, and where their committed baselines live (``scripts/update_baselines.py`` rewrites them)."""

from __future__ import annotations

from pathlib import Path

from videopose_ros.data.synthetic import SynthConfig

REGRESSION_DATA = SynthConfig(sequences=2, frames=30, seed=11, width=320, height=240)
BASELINES = Path(__file__).resolve().parent / "baselines"
EVAL_BASELINE = BASELINES / "eval_shipped_temporal.json"
REPLAY_BASELINE = BASELINES / "replay_shipped_temporal.json"
#: The engine's stages after the network (use_depth, fusion), each with its own pair of baselines;
#: "network" is the paper's form and keeps the file names above.
STAGES = {"network": (False, "none"), "fusion": (False, "static"), "depth": (True, "none"),
          "depth_fusion": (True, "static")}


def baseline_path(kind: str, stage: str) -> Path:
    """The committed baseline of ``kind`` (eval or replay) for one of ``STAGES``."""
    suffix = "" if stage == "network" else f"_{stage}"
    return BASELINES / f"{kind}_shipped_temporal{suffix}.json"
TOLERANCE = 0.5  # AUC points: float rounding across machines moves a few errors across a threshold
SPLIT = "val"  # synthetic data: the last sequence, every frame
