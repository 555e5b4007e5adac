"""Rewrite the regression baselines of the shipped temporal checkpoint (run after changing the
weights): ``.venv/bin/python scripts/update_baselines.py``."""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bags.convert import convert_sequence
from bags.replay import replay
from test.shipped_fixture import BASELINES, REGRESSION_DATA, SPLIT, STAGES, baseline_path
from videopose_ros.data.synthetic import generate_dataset
from videopose_ros.data.ycb_video import load_classes, load_model_points, read_image_set
from videopose_ros.evaluate import evaluate_dataset
from videopose_ros.inference.engine import PoseEstimator
from videopose_ros.inference.frames import EngineConfig
from videopose_ros.model.checkpoint import load_checkpoint


def main() -> None:
    keep = ("classes", "ALL", "boxes")
    BASELINES.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "ycb"
        generate_dataset(root, REGRESSION_DATA, progress=False, workers=1)
        model, classes, _ = load_checkpoint()
        points = {name: load_model_points(root, name) for name in load_classes(root)}
        sequence = read_image_set(root, SPLIT)[0].split("/")[0]
        bag = convert_sequence(root, sequence, Path(tmp) / "bags")
        for stage, (depth, fusion) in STAGES.items():
            table = evaluate_dataset(model, classes, root, split=SPLIT, progress=False, use_depth=depth,
                                     fusion=fusion).to_dict()
            engine = PoseEstimator.from_checkpoint(config=EngineConfig(use_depth=depth, fusion=fusion),
                                                   model_points=points)
            replayed = replay([bag], engine, progress=False)
            for kind, report in (("eval", table), ("replay", replayed)):
                baseline_path(kind, stage).write_text(json.dumps({k: report[k] for k in keep}, indent=2) + "\n")
            print(f"{stage}: ALL ADD-S eval {table['ALL']['ADD-S']:.2f}, replay {replayed['ALL']['ADD-S']:.2f}")


if __name__ == "__main__":
    main()
