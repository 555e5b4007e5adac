"""``videopose bench --backends``: the engine's whole step per backend, side by side in one run.

Each case streams one 640x480 frame (the size a camera gives) through ``PoseEstimator.step``, so
resizing, normalisation, the dense part, the per-object part and the conversion of the outputs
are all counted, with the temporal memory carried from step to step. The configuration of the
shipped checkpoint runs it; the others (``paper``, ``cpu``, ``cpu_object``: the CPU one with the
object-resolution branch) an untrained network (speed does not depend on the weights). Ratios
are eager torch's median over the backend's, measured in the same run; the cost per object is
the slope of the step time between the fewest and the most objects.
"""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from videopose_ros.backends import BACKENDS, PRECISIONS, available_cores, check_choice
from videopose_ros.backends.onnx_export import cache_root
from videopose_ros.bench import CONFIGS
from videopose_ros.data.synthetic import SynthConfig, SyntheticSequence
from videopose_ros.inference.engine import STAGES, PoseEstimator
from videopose_ros.inference.frames import EngineFrame, ExternalBox
from videopose_ros.machine import machine_info
from videopose_ros.model import VideoPose
from videopose_ros.model.checkpoint import load_checkpoint, save_checkpoint

INPUT_SIZE = (640, 480)
DEFAULT_SPECS = ("torch", "torch:bfloat16", "onnxruntime", "openvino", "openvino:bfloat16")


@dataclass(frozen=True)
class BackendSpec:
    """A backend and its precision, written ``name`` or ``name:precision`` on the command line."""

    backend: str
    precision: str = "float32"

    @classmethod
    def parse(cls, text: str) -> BackendSpec:
        name, _, precision = text.partition(":")
        return cls(check_choice("backend", name, BACKENDS), check_choice("precision", precision or "float32",
                                                                         PRECISIONS))

    @property
    def label(self) -> str:
        return self.backend if self.precision == "float32" else f"{self.backend}:{self.precision}"


def checkpoint_for(config_name: str) -> Path | None:
    """The shipped checkpoint (None) where it is of the named configuration, else an untrained
    network of it (made once, in the cache, so that its export is found again)."""
    config = CONFIGS[config_name]
    if load_checkpoint()[0].config == config:
        return None
    path = cache_root() / "bench" / f"{config_name}_untrained.pt"
    if not path.is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        torch.manual_seed(0)
        save_checkpoint(path, VideoPose(config), [f"class_{i + 1}" for i in range(config.num_classes)])
    return path


def per_object_costs(rows: list[dict]) -> list[dict]:
    """Per (config, backend): milliseconds each further object adds to a step, the slope between
    the case with the fewest and the one with the most objects."""
    costs = []
    def key(row: dict) -> tuple[str, str, str]:
        return row["config"], row["backend"], row["precision"]

    for case in dict.fromkeys(map(key, rows)):
        cases = sorted((r["objects"], r["median_ms"]) for r in rows if key(r) == case)
        (low, low_ms), (high, high_ms) = cases[0], cases[-1]
        if high > low:
            costs.append({"config": case[0], "backend": case[1], "precision": case[2],
                          "per_object_ms": round((high_ms - low_ms) / (high - low), 3)})
    return costs


def bench_frames(objects: int, count: int, classes: list[str]) -> list[EngineFrame]:
    """``count`` frames at 640x480 with ``objects`` fixed boxes each: one rendered synthetic image,
    stamped at 30 Hz along the scene's camera path (so the memory is warped every step)."""
    width, height = INPUT_SIZE
    sequence = SyntheticSequence(SynthConfig(sequences=1, frames=count, seed=0, width=width, height=height), 0)
    frame = sequence.frame(0)
    size = 0.25 * min(width, height)
    xs = np.linspace(0.05 * width, 0.95 * width - size, objects)
    ys = np.linspace(0.1 * height, 0.9 * height - size, objects)
    boxes = [ExternalBox(classes[i % len(classes)], np.array([x, y, x + size, y + size]))
             for i, (x, y) in enumerate(zip(xs, ys, strict=True))]
    return [EngineFrame(frame.rgb, frame.K, i / 30.0, sequence.camera_pose(i), boxes) for i in range(count)]


def bench_case(engine: PoseEstimator, objects: int, repeats: int, warmup: int) -> dict:
    """Median and p95 milliseconds of ``engine.step`` (memory warm), frames/s, stage medians."""
    frames = bench_frames(objects, warmup + repeats, engine.classes)
    engine.reset("benchmark case")
    totals: list[float] = []
    stages: dict[str, list[float]] = {name: [] for name in STAGES}
    for i, frame in enumerate(frames):
        if i == warmup:
            engine.backend.wait_until_compiled()  # time the steady state, not the first-use compiles
        start = time.perf_counter()
        engine.step(frame)
        seconds = time.perf_counter() - start
        if i >= warmup:
            totals.append(seconds)
            for name in STAGES:
                stages[name].append(engine.timings[name])
    median = statistics.median(totals)
    return {
        "objects": objects,
        "median_ms": round(1000.0 * median, 3),
        "p95_ms": round(1000.0 * float(np.percentile(totals, 95)), 3),
        "fps": round(len(totals) / sum(totals), 2),
        "stages_ms": {name: round(1000.0 * statistics.median(v), 3) for name, v in stages.items()},
        "repeats": repeats,
    }


def bench_backends(specs: list[BackendSpec], configs: list[str], objects: list[int], repeats: int, warmup: int,
                   threads: int | None = None) -> dict:
    """Every (config, backend, objects) case; ``ratio_to_torch`` is torch float32's median over
    the case's (above 1: faster than eager torch)."""
    rows = []
    for config_name in configs:
        checkpoint = checkpoint_for(config_name)
        for spec in specs:
            start = time.perf_counter()
            engine = PoseEstimator.from_checkpoint(checkpoint, backend=spec.backend, precision=spec.precision,
                                                   threads=threads)
            setup_s = time.perf_counter() - start  # includes the first-use export when not cached
            for count in objects:
                row = {"config": config_name, "backend": spec.backend, "precision": spec.precision,
                       "setup_s": round(setup_s, 2), **bench_case(engine, count, repeats, warmup)}
                rows.append(row)
    reference = {(r["config"], r["objects"]): r["median_ms"] for r in rows
                 if r["backend"] == "torch" and r["precision"] == "float32"}
    for row in rows:
        base = reference.get((row["config"], row["objects"]))
        row["ratio_to_torch"] = round(base / row["median_ms"], 3) if base else None
    return {
        "machine": {**machine_info(), "threads": threads or available_cores(), "torch": torch.__version__},
        "input": f"{INPUT_SIZE[0]}x{INPUT_SIZE[1]}",
        "results": rows,
        "per_object": per_object_costs(rows),
    }


def backends_table(report: dict) -> str:
    """The report as a fixed-width table, one line per case."""
    header = (f"{'config':7} {'backend':18} {'obj':>3} {'median':>8} {'p95':>8} {'fps':>7} {'x torch':>7}  "
              + " ".join(f"{s:>9}" for s in STAGES))
    lines = [header]
    for r in report["results"]:
        ratio = f"{r['ratio_to_torch']:7.2f}" if r["ratio_to_torch"] else f"{'-':>7}"
        label = r["backend"] if r["precision"] == "float32" else f"{r['backend']}:{r['precision']}"
        stages = " ".join(f"{r['stages_ms'][s]:9.2f}" for s in STAGES)
        lines.append(f"{r['config']:7} {label:18} {r['objects']:3d} {r['median_ms']:8.2f} {r['p95_ms']:8.2f} "
                     f"{r['fps']:7.2f} {ratio}  {stages}")
    for cost in report.get("per_object", []):
        label = cost["backend"] if cost["precision"] == "float32" else f"{cost['backend']}:{cost['precision']}"
        lines.append(f"{cost['config']:7} {label:18} each further object: {cost['per_object_ms']:.2f} ms")
    return "\n".join(lines)
