"""Regression of the shipped temporal checkpoint: a fixed synthetic sequence, evaluated directly
and through convert -> replay, gives the committed baselines (within ``TOLERANCE``), for the
network alone and with each of the depth and fusion stages."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from bags.convert import convert_sequence
from bags.replay import regressions, replay
from test.shipped_fixture import REGRESSION_DATA, SPLIT, STAGES, TOLERANCE, baseline_path
from videopose_ros.data.synthetic import generate_dataset
from videopose_ros.data.ycb_video import load_classes, load_model_points, read_image_set
from videopose_ros.evaluate import evaluate_dataset
from videopose_ros.inference.engine import PoseEstimator
from videopose_ros.inference.frames import EngineConfig
from videopose_ros.model.checkpoint import load_checkpoint
from videopose_ros.weights import SINGLE_FRAME, TEMPORAL, WEIGHTS_DIR

COLUMNS = ("ADD", "ADD-S", "ADD(-S)", "<2cm")


@pytest.fixture(scope="module")
def regression_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("regression") / "ycb"
    generate_dataset(root, REGRESSION_DATA, progress=False, workers=1)
    return root


def _close(now: dict, base: dict) -> None:
    assert now["count"] == base["count"]
    for column in COLUMNS:
        assert now[column] == pytest.approx(base[column], abs=TOLERANCE), column


def test_both_checkpoints_ship_small_and_load() -> None:
    for name in (TEMPORAL, SINGLE_FRAME):
        path = WEIGHTS_DIR / name
        assert path.stat().st_size < 20e6, name
        model, classes, _ = load_checkpoint(path)
        assert len(classes) == 21 and model.temporal.has_memory == (name == TEMPORAL)
    assert "single" in SINGLE_FRAME and "single" not in TEMPORAL


@pytest.mark.parametrize("stage", STAGES)
def test_eval_of_the_shipped_model_matches_its_baseline(regression_root: Path, stage: str) -> None:
    depth, fusion = STAGES[stage]
    model, classes, _ = load_checkpoint()  # the default: the shipped temporal model
    table = evaluate_dataset(model, classes, regression_root, split=SPLIT, progress=False, use_depth=depth,
                             fusion=fusion).to_dict()
    baseline = json.loads(baseline_path("eval", stage).read_text())
    _close(table["ALL"], baseline["ALL"])


@pytest.mark.parametrize("stage", STAGES)
def test_convert_and_replay_match_the_baseline_and_eval(regression_root: Path, tmp_path: Path, stage: str) -> None:
    depth, fusion = STAGES[stage]
    sequence = read_image_set(regression_root, SPLIT)[0].split("/")[0]
    bag = convert_sequence(regression_root, sequence, tmp_path)
    points = {name: load_model_points(regression_root, name) for name in load_classes(regression_root)}
    engine = PoseEstimator.from_checkpoint(config=EngineConfig(use_depth=depth, fusion=fusion), model_points=points)
    report = replay([bag], engine, progress=False)
    baseline = json.loads(baseline_path("replay", stage).read_text())
    _close(report["ALL"], baseline["ALL"])
    assert regressions(report, baseline, TOLERANCE) == []
    if not depth:  # replay of the converted sequence = eval of the sequence (depth: the bag rounds it to mm)
        _close(report["ALL"], json.loads(baseline_path("eval", stage).read_text())["ALL"])
