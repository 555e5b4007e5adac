"""Conversion speed against the time to merely read the same files, measured in one run."""

from __future__ import annotations

import bisect
import statistics
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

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


@dataclass
class EnginePass:
    """One pass of the bare engine over a bag's frames."""

    step_ms: list[float] = field(default_factory=list)  # each step's own time
    latency_ms: list[float] = field(default_factory=list)  # paced: from the frame's due time to its poses
    skipped: int = 0  # paced: frames passed over because a newer one was due when a step ended

    def add(self, other: EnginePass) -> None:
        """Another pass's frames counted into this one."""
        self.step_ms += other.step_ms
        self.latency_ms += other.latency_ms
        self.skipped += other.skipped


def _engine_pass(engine: object, inputs: list, due_s: list[float] | None,
                 stages: dict[str, list[float]] | None = None,
                 clock: Callable[[], float] = time.perf_counter,
                 sleep: Callable[[float], None] = time.sleep) -> EnginePass:
    """The engine over ``inputs`` from a fresh memory: back to back, or fed at the times in
    ``due_s`` (seconds from the first) with the node's policy, sleeping until a frame is due and,
    when a step ends after later frames came due, taking the newest and skipping the rest. The
    paced latency is then the bare engine's "stamp to poses" at the node's input rate, waiting
    included. Per-stage milliseconds go to ``stages``. ``clock`` and ``sleep`` are the time source
    (a test passes a simulated one, so that the schedule does not depend on the machine's load)."""
    engine.reset()
    out = EnginePass()
    start = clock()
    index = 0
    while index < len(inputs):
        if due_s is not None:
            newest_due = bisect.bisect_right(due_s, clock() - start) - 1
            if newest_due > index:
                out.skipped += newest_due - index
                index = newest_due
            sleep(max(0.0, start + due_s[index] - clock()))
        begin = clock()
        engine.step(inputs[index])
        end = clock()
        out.step_ms.append(1000.0 * (end - begin))
        if due_s is not None:
            out.latency_ms.append(1000.0 * (end - start - due_s[index]))
        if stages is not None:
            for name, seconds in engine.timings.items():
                stages.setdefault(name, []).append(1000.0 * seconds)
        index += 1
    return out


def _median(values: list[float]) -> float:
    return round(statistics.median(values), 2)


def bench_node(bag: str | Path, checkpoint: str | Path | None, boxes: str = "gt", rate: float = 1.0,
               backend: str = "torch", precision: str = "float32", use_depth: bool = False,
               fusion: str = "static", threads: int | None = None) -> dict:
    """The node end to end on a bag played at its recorded rate (frames/s out, latency from image
    publication to the node's publication of the poses, and to their arrival one hop further; see
    ``bags.live.latency_summary``), against, in one run: the transport floor (the same bag into
    ``echo_node``, which answers each image at once) and the bare engine on the same frames and
    backend, timed back to back and fed at the bag's rate with the node's newest-frame-wins policy
    (an engine that waits between frames runs slower on this machine, and at a high rate a frame
    waits for the previous one, so the paced latency is the like-for-like one). The player reads
    the bag before playback, so that decompressing it takes no CPU from the node while it runs.
    ``use_depth``, ``fusion`` and ``threads`` are the node's parameters (and the engine's settings) of
    that name (``threads`` None: the node's default)."""
    import torch

    from bags.live import ECHO_NODE_MODULE, latency_summary, run_live
    from bags.reader import read_frames
    from videopose_ros.inference.engine import PoseEstimator
    from videopose_ros.inference.frames import EngineConfig
    from videopose_ros.machine import machine_info

    frames = list(read_frames(bag, depth=use_depth))
    if len(frames) < 2:
        raise ValueError(f"{bag}: bench --node needs a bag of at least 2 frames, it has {len(frames)}")
    inputs = [frame.engine_input(boxes) for frame in frames]
    due_s = [(frame.stamp_ns - frames[0].stamp_ns) / 1e9 / rate for frame in frames]
    engine = PoseEstimator.from_checkpoint(checkpoint, backend=backend, precision=precision,  # exports first
                                           config=EngineConfig(use_depth=use_depth, fusion=fusion), threads=threads)
    _engine_pass(engine, inputs, None)  # warm-up: OpenVINO compiles its per-object-count graphs here
    engine.backend.wait_until_compiled()
    floor = latency_summary(run_live(bag, None, boxes=boxes, rate=rate, module=ECHO_NODE_MODULE, preload=True))
    parameters = {"backend": backend, "precision": precision, "use_depth": use_depth, "fusion": fusion,
                  "threads": threads or 0}
    run = run_live(bag, checkpoint, boxes=boxes, rate=rate, preload=True, parameters=parameters)
    node = latency_summary(run)
    back_to_back, paced, stages = EnginePass(), EnginePass(), {}
    for _ in range(2):  # alternated, so that a slow spell of the machine touches both alike
        back_to_back.add(_engine_pass(engine, inputs, None))
        paced.add(_engine_pass(engine, inputs, due_s, stages))
    engine_ms, paced_ms, paced_latency = (_median(back_to_back.step_ms), _median(paced.step_ms),
                                          _median(paced.latency_ms))
    size = f"{frames[0].frame.rgb.shape[1]}x{frames[0].frame.rgb.shape[0]}"
    latency = node.get("latency_median_ms")
    return {
        "machine": machine_info(),
        "bag": str(bag), "input": size, "backend": backend, "precision": precision, "boxes": boxes,
        "use_depth": use_depth, "fusion": fusion, "threads": threads,
        "frames": len(frames), "player": "preloaded",
        "input_rate_hz": round((len(frames) - 1) / due_s[-1], 2),
        "torch_threads": torch.get_num_threads(), "node": {k: round(v, 2) for k, v in node.items()},
        "node_skipped": run.diagnostics.get("skipped"),
        # the node's own per-stage medians (from its last /diagnostics), where its latency goes
        "node_stages_median_ms": {k[len("stage_"):-len("_ms")]: v for k, v in run.diagnostics.items()
                                  if k.startswith("stage_")},
        # the same bag into a node that answers each image at once: one DDS hop and a callback to
        # its publication, two hops and two callbacks to the delivery
        "transport_floor": {k: round(v, 2) for k, v in floor.items()},
        # the bare engine: back to back (step time), and fed at the bag's rate as the node is fed
        # (step time; latency from each frame's due time, waiting for the previous step included)
        "engine_median_ms": engine_ms,
        "engine_frames_per_s": round(1000.0 / engine_ms, 2),
        "engine_paced_median_ms": paced_ms,
        "engine_paced_latency_median_ms": paced_latency,
        "engine_paced_latency_p95_ms": round(float(np.percentile(paced.latency_ms, 95)), 2),
        "engine_paced_skipped": paced.skipped,  # over both paced passes
        "engine_paced_stages_median_ms": {k: _median(v) for k, v in stages.items()},
        # the node's latency (image publication -> poses published) against the engine's step time
        # back to back, and against the paced engine's latency: the like-for-like comparison
        "latency_over_engine": round(latency / engine_ms - 1.0, 3) if latency else None,
        "latency_over_paced_engine": round(latency / paced_latency - 1.0, 3) if latency else None,
        "floor_over_paced_engine": (round(floor["latency_median_ms"] / paced_latency, 3)
                                    if floor.get("outputs") else None),
    }
