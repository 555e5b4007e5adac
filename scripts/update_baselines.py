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
from test.shipped_fixture import EVAL_BASELINE, REGRESSION_DATA, REPLAY_BASELINE, SPLIT
from videopose_ros.data.synthetic import generate_dataset
from videopose_ros.data.ycb_video import read_image_set
from videopose_ros.evaluate import evaluate_dataset
from videopose_ros.inference.engine import PoseEstimator
from videopose_ros.model.checkpoint import load_checkpoint


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "ycb"
        generate_dataset(root, REGRESSION_DATA, progress=False, workers=1)
        model, classes, _ = load_checkpoint()
        table = evaluate_dataset(model, classes, root, split=SPLIT, progress=False).to_dict()
        sequence = read_image_set(root, SPLIT)[0].split("/")[0]
        bag = convert_sequence(root, sequence, Path(tmp) / "bags")
        replayed = replay([bag], PoseEstimator.from_checkpoint(), progress=False)
    keep = ("classes", "ALL", "boxes")
    EVAL_BASELINE.parent.mkdir(parents=True, exist_ok=True)
    EVAL_BASELINE.write_text(json.dumps({k: table[k] for k in keep}, indent=2) + "\n")
    REPLAY_BASELINE.write_text(json.dumps({k: replayed[k] for k in keep}, indent=2) + "\n")
    print(f"wrote {EVAL_BASELINE} and {REPLAY_BASELINE}: ALL ADD-S {table['ALL']['ADD-S']:.2f}")


if __name__ == "__main__":
    main()
