"""The depth / fusion ablation the README reports: every combination of the engine's stages after
the network (network alone, + fusion, + depth, + both) on held-out synthetic sets, with
ground-truth and label-head boxes, for a checkpoint and for the trivial baseline run the same
way: the untrained CPU model with the paper's absolute Tz, which puts each object at its box
centre at 1 m with the identity rotation.

    .venv/bin/python scripts/evaluate_stages.py out/data/test13 out/data/test14 --out docs/results/stages

Each set is scored on every frame of every sequence (``image_sets/all.txt`` is written so).
Writes ``stages.json`` (every report) and ``stages.md`` (the table).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from videopose_ros.data.ycb_video import load_classes, write_every_frame_set
from videopose_ros.evaluate import evaluate_dataset
from videopose_ros.model import CPU, VideoPose
from videopose_ros.model.checkpoint import load_checkpoint
from videopose_ros.weights import default_checkpoint

STAGES = {"network alone": (False, "none"), "+ fusion": (False, "static"), "+ depth": (True, "none"),
          "+ depth + fusion": (True, "static")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", nargs="+", help="held-out dataset roots (seeds never used in training)")
    parser.add_argument("--checkpoint", help="default: the shipped temporal model")
    parser.add_argument("--out", default="docs/results/stages")
    parser.add_argument("--models", nargs="+", choices=["trained", "baseline"], default=["trained", "baseline"])
    parser.add_argument("--name", help="output file stem (default: stages, or stages_<models> for a subset)")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    checkpoint = args.checkpoint or default_checkpoint()
    torch.manual_seed(0)
    baseline = VideoPose(dataclasses.replace(CPU, tz="absolute", rotation="egocentric"))
    models = {"trained": load_checkpoint(checkpoint)[0], "baseline": baseline}
    wanted = set(args.models)
    reports: dict[str, dict] = {}
    lines = ["| set | boxes | model | stages | ADD | ADD-S | <2cm | rotation median (deg) | translation median (cm) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for data in map(Path, args.data):
        write_every_frame_set(data)
        classes = load_classes(data)
        for boxes in ("gt", "predicted"):
            for model_name, model in models.items():
                if model_name not in wanted:
                    continue
                if model_name == "baseline" and boxes == "predicted":
                    continue  # an untrained label head proposes nothing to score
                for stage, (depth, fusion) in STAGES.items():
                    report = evaluate_dataset(model, classes, data, split="all", boxes=boxes, progress=False,
                                              use_depth=depth, fusion=fusion).to_dict()
                    reports[f"{data.name} / {boxes} / {model_name} / {stage}"] = report
                    row = report["ALL"]
                    lines.append(f"| {data.name} | {boxes} | {model_name} | {stage} | {row['ADD']:.1f} | "
                                 f"{row['ADD-S']:.1f} | {row['<2cm']:.1f} | {report.get('rotation_median_deg', 0):.0f} "
                                 f"| {report.get('translation_median_cm', 0):.2f} |")
                    print(lines[-1], flush=True)
    name = args.name or ("stages" if wanted == set(models) else "stages_" + "_".join(sorted(wanted)))
    (out / f"{name}.json").write_text(json.dumps({"checkpoint": str(checkpoint), "reports": reports}, indent=2))
    (out / f"{name}.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
