"""Evaluate the shipped checkpoints and their trivial baselines on held-out synthetic data, the way
the README reports them: per-object tables with ground-truth and predicted boxes, the
accuracy-threshold curves, the key-frame-position ablation and the float16 check.

    .venv/bin/python scripts/evaluate_shipped.py --data out/data/test --out docs/results \\
        [--full-temporal CKPT --full-single CKPT]

The held-out set is every frame of every sequence of ``--data`` (``image_sets/all.txt`` is
written so).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from videopose_ros.data.ycb_video import load_classes, read_image_set, write_every_frame_set
from videopose_ros.evaluate import evaluate_dataset, evaluate_positions, positions_markdown
from videopose_ros.model import CPU, VideoPose
from videopose_ros.model.checkpoint import load_checkpoint
from videopose_ros.plots import plot_accuracy_curves
from videopose_ros.weights import SINGLE_FRAME, TEMPORAL, WEIGHTS_DIR


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default="out/data/test")
    parser.add_argument("--out", default="docs/results")
    parser.add_argument("--full-temporal", help="the float32 snapshot the shipped temporal file came from")
    parser.add_argument("--full-single", help="the float32 snapshot the shipped single-frame file came from")
    parser.add_argument("--max-keyframes", type=int, default=40)
    args = parser.parse_args()
    torch.set_num_threads(2)
    root, out = Path(args.data), Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    everything = read_image_set(root, write_every_frame_set(root))
    classes = load_classes(root)
    torch.manual_seed(0)
    models = {
        "temporal (rnn)": load_checkpoint(WEIGHTS_DIR / TEMPORAL)[0],
        "single-frame": load_checkpoint(WEIGHTS_DIR / SINGLE_FRAME)[0],
        "untrained cpu model": VideoPose(CPU),
        "box centre, 1 m": VideoPose(dataclasses.replace(CPU, tz="absolute", rotation="egocentric")),
    }
    report: dict = {"data": str(root), "frames": len(everything)}
    for boxes in ("gt", "predicted"):
        tables = {}
        for name, model in models.items():
            result = evaluate_dataset(model, classes, root, split="all", boxes=boxes, progress=False)
            tables[name] = result.table
            report[f"{name} / {boxes}"] = result.to_dict()
            (out / f"{name.split()[0]}_{boxes}.md").write_text(result.table.to_markdown())
            row = result.to_dict()["ALL"]
            print(f"{boxes:9} {name:22} ADD {row['ADD']:5.1f} ADD-S {row['ADD-S']:5.1f} ADD(-S) {row['ADD(-S)']:5.1f} "
                  f"<2cm {row['<2cm']:5.1f}  mIoU {result.label_iou.mean():5.1f}  "
                  f"{result.frames_run / result.seconds:5.1f} frames/s", flush=True)
        for path in plot_accuracy_curves(tables, out / f"curves_{boxes}"):
            print(f"wrote {path}")
    for name in ("temporal (rnn)", "single-frame"):
        positions = evaluate_positions(models[name], classes, root, [2, 5, 10, 15, 19], split="all",
                                       max_keyframes=args.max_keyframes, progress=False)
        report[f"{name} / positions"] = positions
        (out / f"{name.split()[0]}_positions.md").write_text(positions_markdown(positions))
        print(name, "key-frame positions\n" + positions_markdown(positions), flush=True)
    for name, full in (("temporal (rnn)", args.full_temporal), ("single-frame", args.full_single)):
        if full:
            result = evaluate_dataset(load_checkpoint(full)[0], classes, root, split="all", progress=False)
            row = result.to_dict()["ALL"]
            report[f"{name} / float32"] = result.to_dict()
            print(f"float32 {name}: ADD-S {row['ADD-S']:.2f} ADD {row['ADD']:.2f}")
    (out / "results.json").write_text(json.dumps(report, indent=2))
    print(f"wrote {out / 'results.json'}")


if __name__ == "__main__":
    main()
