"""Training throughput, alternated in one run: one optimiser step of each setting in turn, on the
same pre-loaded batches (loading is not timed), so that the machine's drift hits every setting
alike. Reports the median clip frames/s of each and its ratio to the first.

    .venv/bin/python scripts/bench_training.py --data out/data/train_obj --out docs/results/bench_training.json

Where bf16 is emulated (no AVX-512 BF16 or AMX) its settings take minutes a step: ``--only float32``.

The settings: the previous CPU model in float32 (the 8.1 clip frames/s that issue 16 starts from),
the object-resolution model trained jointly (encoder and decoders too) in float32 and in bf16
autocast, and its object-branch stage (no encoder; batch 8) in float32 and bf16 (bf16 pays only
where the CPU computes it in hardware: AVX-512 BF16 or AMX; elsewhere it is emulated).
"""

from __future__ import annotations

import argparse
import itertools
import json
import statistics
import sys
import time
from pathlib import Path

import torch
from torch.utils.data import DataLoader

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from videopose_ros.data.clips import YCBVideoClips
from videopose_ros.machine import machine_info
from videopose_ros.model import VideoPose
from videopose_ros.train import class_points, clip_loss, make_optimizer, symmetric_mask
from videopose_ros.train_config import TrainConfig, apply_overrides

REPO = Path(__file__).resolve().parents[1]
SETTINGS = {
    "previous CPU model, joint, float32": ("train_cpu.yaml", ["schedule.batch_size=2"]),
    "object model, joint, float32": ("train_cpu_object.yaml", ["schedule.batch_size=2", "schedule.dense=true"]),
    "object model, joint, bf16": ("train_cpu_object.yaml", ["schedule.batch_size=2", "schedule.dense=true",
                                                             "schedule.bf16=true"]),
    "object model, object-branch stage, float32": ("train_cpu_object.yaml", ["schedule.batch_size=8"]),
    "object model, object-branch stage, bf16": ("train_cpu_object.yaml", ["schedule.batch_size=8",
                                                                           "schedule.bf16=true"]),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True, help="a training set (YCB-Video layout)")
    parser.add_argument("--steps", type=int, default=8, help="timed steps per setting (after 2 untimed)")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--only", nargs="+", metavar="TEXT",
                        help="run only the settings whose name contains one of these (e.g. 'object-branch')")
    parser.add_argument("--out", help="also write the JSON here")
    args = parser.parse_args()
    settings = {name: setting for name, setting in SETTINGS.items()
                if not args.only or any(text in name for text in args.only)}
    if not settings:
        parser.error(f"--only matches none of: {', '.join(SETTINGS)}")
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    runs = {}
    for name, (config_file, overrides) in settings.items():
        config = apply_overrides(TrainConfig.from_yaml(REPO / "config" / config_file),
                                 [f"data.root={args.data}", "clip.clip_length=4", "clip.max_step=4", *overrides])
        clips = YCBVideoClips(config.data.root, config.data.split, config.clip, seed=0)
        loader = DataLoader(clips, batch_size=config.schedule.batch_size, shuffle=True,
                            generator=torch.Generator().manual_seed(0))
        batches = list(itertools.islice(iter(loader), args.steps + 2))
        model = VideoPose(config.model).train()
        runs[name] = {
            "config": config, "model": model, "optimizer": make_optimizer(model, config.schedule.lr),
            "batches": batches, "points": class_points(config.data.root, clips.classes, config.data.model_points),
            "symmetric": symmetric_mask(clips.classes), "seconds": [],
        }
    for step in range(args.steps + 2):
        for run in runs.values():
            config, batch = run["config"], run["batches"][step]
            start = time.perf_counter()
            terms = clip_loss(run["model"], batch, run["points"], run["symmetric"], dense=config.schedule.dense,
                              bf16=config.schedule.bf16)
            loss = terms.total(config.loss)
            run["optimizer"].zero_grad(set_to_none=True)
            loss.backward()
            run["optimizer"].step()
            if step >= 2:
                run["seconds"].append(time.perf_counter() - start)
    first = None
    results = []
    for name, run in runs.items():
        frames = run["config"].schedule.batch_size * run["config"].clip.clip_length
        rate = frames / statistics.median(run["seconds"])
        first = first or rate
        results.append({"setting": name, "clip_frames_per_step": frames, "clip_frames_per_s": round(rate, 2),
                        "ratio_to_first": round(rate / first, 2), "steps": len(run["seconds"])})
        print(f"{name:42} {rate:6.2f} clip frames/s  x{rate / first:.2f}")
    report = {"machine": {**machine_info(), "threads": args.threads, "torch": torch.__version__},
              "data": args.data, "results": results}
    if args.out:
        Path(args.out).write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
