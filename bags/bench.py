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


def _engine_ms(engine: object, inputs: list, due_s: list[float] | None,
               stages: dict[str, list[float]] | None = None) -> list[float]:
    """Milliseconds per engine step over ``inputs`` from a fresh memory: back to back, or each
    step started at its time in ``due_s`` (seconds from the first), sleeping in between as the
    node's inference thread waits for its next frame. Per-stage milliseconds go to ``stages``."""
    engine.reset()
    times = []
    start = time.perf_counter()
    for index, frame in enumerate(inputs):
        if due_s is not None:
            time.sleep(max(0.0, start + due_s[index] - time.perf_counter()))
        begin = time.perf_counter()
        engine.step(frame)
        times.append(1000.0 * (time.perf_counter() - begin))
        if stages is not None:
            for name, seconds in engine.timings.items():
                stages.setdefault(name, []).append(1000.0 * seconds)
    return times


def _median(values: list[float]) -> float:
    return round(statistics.median(values), 2)


def bench_node(bag: str | Path, checkpoint: str | Path | None, boxes: str = "gt", rate: float = 1.0,
               backend: str = "torch", precision: str = "float32") -> dict:
    """The node end to end on a bag played at its recorded rate (frames/s out, latency from image
    publication to pose reception), against, in one run: the transport floor (the same bag into
    ``echo_node``, which answers each image at once) and the bare engine on the same frames and
    backend, timed both back to back and fed at the bag's rate (an engine that waits between
    frames runs slower on this machine, so the paced time is the like-for-like one)."""
    import torch

    from bags.live import ECHO_NODE_MODULE, latency_summary, run_live
    from bags.reader import read_frames
    from videopose_ros.engine import PoseEstimator

    frames = list(read_frames(bag))
    if len(frames) < 2:
        raise ValueError(f"{bag}: bench --node needs a bag of at least 2 frames, it has {len(frames)}")
    inputs = [frame.engine_input(boxes) for frame in frames]
    due_s = [(frame.stamp_ns - frames[0].stamp_ns) / 1e9 / rate for frame in frames]
    engine = PoseEstimator.from_checkpoint(checkpoint, backend=backend, precision=precision)  # exports first
    _engine_ms(engine, inputs, None)  # warm-up: OpenVINO compiles its per-object-count graphs here
    engine.backend.wait_until_compiled()
    floor = latency_summary(run_live(bag, None, boxes=boxes, rate=rate, module=ECHO_NODE_MODULE))
    run = run_live(bag, checkpoint, boxes=boxes, rate=rate, parameters={"backend": backend, "precision": precision})
    node = latency_summary(run)
    back_to_back, paced, stages = [], [], {}
    for _ in range(2):  # alternated, so that a slow spell of the machine touches both alike
        back_to_back += _engine_ms(engine, inputs, None)
        paced += _engine_ms(engine, inputs, due_s, stages)
    engine_ms, paced_ms = _median(back_to_back), _median(paced)
    size = f"{frames[0].frame.rgb.shape[1]}x{frames[0].frame.rgb.shape[0]}"
    latency = node.get("latency_median_ms")
    return {
        "bag": str(bag), "input": size, "backend": backend, "precision": precision, "boxes": boxes,
        "frames": len(frames),
        "input_rate_hz": round((len(frames) - 1) / due_s[-1], 2),
        "torch_threads": torch.get_num_threads(), "node": {k: round(v, 2) for k, v in node.items()},
        "node_skipped": run.diagnostics.get("skipped"),
        # the node's own per-stage medians (from its last /diagnostics), where its latency goes
        "node_stages_median_ms": {k[len("stage_"):-len("_ms")]: v for k, v in run.diagnostics.items()
                                  if k.startswith("stage_")},
        # the same bag into a node that answers each image at once: two DDS hops and two callbacks
        "transport_floor": {k: round(v, 2) for k, v in floor.items()},
        "engine_median_ms": engine_ms,
        "engine_paced_median_ms": paced_ms,
        "engine_frames_per_s": round(1000.0 / engine_ms, 2),
        "engine_paced_stages_median_ms": {k: _median(v) for k, v in stages.items()},
        # image publication -> poses received, against the engine's own time for a frame
        "latency_over_engine": round(latency / engine_ms - 1.0, 3) if latency else None,
        "latency_over_paced_engine": round(latency / paced_ms - 1.0, 3) if latency else None,
        "floor_over_paced_engine": round(floor["latency_median_ms"] / paced_ms, 3) if floor.get("outputs") else None,
    }
