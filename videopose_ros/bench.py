"""``videopose bench``: forward time per stage of the streaming step in eager torch (as the engine
runs it: BatchNorm folded, channels-last on the CPU), for the paper and the CPU configuration, with
1 and 5 objects; the median of repeated runs after warm-up. ``--backends`` times whole engine steps
per backend instead (``bench_backends``)."""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections import defaultdict
from collections.abc import Iterator
from contextlib import contextmanager

import torch

from videopose_ros.backends import TorchBackend
from videopose_ros.machine import machine_info
from videopose_ros.model import CPU, CPU_OBJECT, PAPER, ModelConfig, Rois, VideoPose

CONFIGS: dict[str, ModelConfig] = {"paper": PAPER, "cpu": CPU, "cpu_object": CPU_OBJECT}
STAGES = ("encoder", "decoders", "object_branch", "roi_align", "warp", "temporal", "heads")


_CPU = torch.device("cpu")


def _synchronise(device: torch.device) -> None:
    """Wait for queued GPU work, so that wall-clock times cover it (a no-op on the CPU)."""
    if device.type == "cuda":
        torch.cuda.synchronize(device)


class StageTimer:
    """Collects wall-clock seconds per named stage; the model calls it around each stage."""

    def __init__(self, device: torch.device = _CPU) -> None:
        self.device = device
        self.seconds: dict[str, float] = defaultdict(float)

    @contextmanager
    def __call__(self, name: str) -> Iterator[None]:
        _synchronise(self.device)
        start = time.perf_counter()
        try:
            yield
        finally:
            _synchronise(self.device)
            self.seconds[name] += time.perf_counter() - start


def _scene(
    config: ModelConfig, objects: int, device: torch.device
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, Rois]:
    """A frame, YCB-like intrinsics at the model size, a camera pose and ``objects`` boxes."""
    h, w = config.input_height, config.input_width
    generator = torch.Generator().manual_seed(0)
    image = torch.rand(1, 3, h, w, generator=generator)
    s = w / 640.0
    K = torch.tensor([[[1066.778 * s, 0.0, 312.99 * s], [0.0, 1067.487 * s, 241.31 * s], [0.0, 0.0, 1.0]]])
    size = 0.25 * min(h, w)
    x = torch.linspace(0.05 * w, 0.95 * w - size, objects)
    y = torch.linspace(0.1 * h, 0.9 * h - size, objects)
    boxes = torch.stack([x, y, x + size, y + size], dim=1)
    rois = Rois(boxes.to(device), torch.zeros(objects, dtype=torch.long, device=device),
                (torch.arange(objects) % config.num_classes + 1).to(device))
    return image.to(device), K.to(device), torch.eye(4, device=device)[None], rois


def bench_config(
    name: str, config: ModelConfig, objects: int, repeats: int, warmup: int, device: torch.device
) -> dict:
    """Median per-stage and total milliseconds of ``VideoPose.step`` with a warm temporal state."""
    torch.manual_seed(0)
    runner = TorchBackend(VideoPose(config), device, threads=torch.get_num_threads())  # as the engine runs it
    model = runner.model
    image, K, pose, rois = _scene(config, objects, device)
    if runner.channels_last:
        image = image.contiguous(memory_format=torch.channels_last)
    timer = StageTimer(device)
    samples: dict[str, list[float]] = defaultdict(list)
    with torch.inference_mode():
        state = model.step(image, K, pose, rois).state
        for i in range(warmup + repeats):
            timer.seconds.clear()
            model.stage_timer = timer
            _synchronise(device)
            start = time.perf_counter()
            model.step(image, K, pose, rois, state)
            _synchronise(device)
            total = time.perf_counter() - start
            model.stage_timer = None
            if i >= warmup:
                samples["total"].append(total)
                for stage in STAGES:
                    samples[stage].append(timer.seconds.get(stage, 0.0))
    median_ms = {k: 1000.0 * statistics.median(v) for k, v in samples.items()}
    return {
        "config": name,
        "device": str(device),
        "input": f"{config.input_width}x{config.input_height}",
        "temporal": config.temporal,
        "objects": objects,
        "parameters": sum(p.numel() for p in model.parameters()),
        "stages_ms": {stage: round(median_ms[stage], 3) for stage in STAGES},
        "total_ms": round(median_ms["total"], 3),
        "fps": round(1000.0 / median_ms["total"], 2),
        "repeats": repeats,
    }


def run_bench(args: argparse.Namespace) -> None:
    if args.threads:
        torch.set_num_threads(args.threads)
    try:
        device = torch.device(args.device)
    except RuntimeError as exc:
        raise ValueError(f"--device {args.device}: {exc}") from exc
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ValueError("--device cuda: this torch build sees no CUDA device")
    results = [
        bench_config(name, CONFIGS[name], objects, args.repeats, args.warmup, device)
        for name in args.configs
        for objects in args.objects
    ]
    report = {
        "machine": {**machine_info(), "torch_threads": torch.get_num_threads(), "torch": torch.__version__,
                    "device": torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu"},
        "results": results,
    }
    text = json.dumps(report, indent=2)
    if args.out:
        with open(args.out, "w") as handle:
            handle.write(text + "\n")
    if args.json:
        print(text)
        return
    header = f"{'config':8} {'input':9} {'obj':>3} " + " ".join(f"{s:>9}" for s in STAGES) + f" {'total':>9} {'fps':>7}"
    print(header)
    for r in results:
        stages = " ".join(f"{r['stages_ms'][s]:9.2f}" for s in STAGES)
        print(f"{r['config']:8} {r['input']:9} {r['objects']:3d} {stages} {r['total_ms']:9.2f} {r['fps']:7.2f}")
