"""Conversion speed against the time to merely read the same files, measured in one run."""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

from bags.convert import convert_sequence
from videopose_ros.data.ycb_video import list_frames, load_classes, load_frame


def bench_convert(root: str | Path, sequence: str | None = None, repeats: int = 3) -> dict:
    """Median seconds of reading every frame of a sequence (``load_frame``: the PNG, MAT and box
    files that the converter reads) and of converting it to a zstd MCAP bag, alternated."""
    root = Path(root)
    sequence = sequence or sorted(p.name for p in (root / "data").iterdir() if p.is_dir())[0]
    classes = load_classes(root)
    frame_ids = list_frames(root, sequence)
    read_s, convert_s = [], []
    with tempfile.TemporaryDirectory() as out:
        for _ in range(repeats):
            start = time.perf_counter()
            for frame_id in frame_ids:
                load_frame(root, frame_id, classes)
            read_s.append(time.perf_counter() - start)
            start = time.perf_counter()
            bag = convert_sequence(root, sequence, out)
            convert_s.append(time.perf_counter() - start)
        size = sum(f.stat().st_size for f in bag.glob("*.mcap"))
    first = load_frame(root, frame_ids[0], classes)
    read, convert = statistics.median(read_s), statistics.median(convert_s)
    return {
        "sequence": sequence, "frames": len(frame_ids), "size": f"{first.rgb.shape[1]}x{first.rgb.shape[0]}",
        "read_s": round(read, 3), "convert_s": round(convert, 3), "ratio": round(convert / read, 3),
        "read_frames_per_s": round(len(frame_ids) / read, 1),
        "convert_frames_per_s": round(len(frame_ids) / convert, 1),
        "bag_mb": round(size / 1e6, 2), "repeats": repeats,
    }


def bench_node(bag: str | Path, checkpoint: str | Path | None, boxes: str = "gt", rate: float = 1.0,
               backend: str = "torch", precision: str = "float32") -> dict:
    """The node end to end on a bag played at its recorded rate (frames/s out, latency from image
    publication to pose reception) against the bare engine on the same frames and backend, in one run."""
    import torch

    from bags.live import latency_summary, run_live
    from bags.reader import read_frames
    from videopose_ros.engine import PoseEstimator

    engine = PoseEstimator.from_checkpoint(checkpoint, backend=backend, precision=precision)  # exports first
    run = run_live(bag, checkpoint, boxes=boxes, rate=rate, parameters={"backend": backend, "precision": precision})
    node = latency_summary(run)
    frames = list(read_frames(bag))
    times = []
    stages: dict[str, list[float]] = {}
    for frame in frames:
        inputs = frame.engine_input(boxes)
        start = time.perf_counter()
        engine.step(inputs)
        times.append(time.perf_counter() - start)
        for name, seconds in engine.timings.items():
            stages.setdefault(name, []).append(seconds)
    engine_ms = 1000.0 * statistics.median(times[3:] if len(times) > 6 else times)
    played = len(frames) / ((frames[-1].stamp_ns - frames[0].stamp_ns) / 1e9 / rate) if len(frames) > 1 else 0.0
    size = f"{frames[0].frame.rgb.shape[1]}x{frames[0].frame.rgb.shape[0]}"
    return {
        "bag": str(bag), "input": size, "backend": backend, "precision": precision, "frames": len(frames),
        "input_rate_hz": round(played, 2),
        "torch_threads": torch.get_num_threads(), "node": {k: round(v, 2) for k, v in node.items()},
        "node_skipped": run.diagnostics.get("skipped"),
        # the node's own per-stage medians (from its last /diagnostics), where its latency goes
        "node_stages_median_ms": {k[len("stage_"):-len("_ms")]: v for k, v in run.diagnostics.items()
                                  if k.startswith("stage_")},
        "engine_median_ms": round(engine_ms, 2),
        "engine_frames_per_s": round(1000.0 / engine_ms, 2),
        "engine_stages_median_ms": {k: round(1000.0 * statistics.median(v), 2) for k, v in stages.items()},
        # image publication -> poses received, against the engine's own time for a frame
        "latency_over_engine": round(node["latency_median_ms"] / engine_ms - 1.0, 3) if node.get("outputs") else None,
    }
