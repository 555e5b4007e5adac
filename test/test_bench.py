"""`videopose bench`: JSON with every stage, medians that add up within the total."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest

from videopose_ros.bench import STAGES, StageTimer
from videopose_ros.bench_backends import BackendSpec
from videopose_ros.inference.engine import STAGES as ENGINE_STAGES


def test_stage_timer_accumulates_per_name() -> None:
    timer = StageTimer()
    for _ in range(2):
        with timer("a"):
            time.sleep(0.001)
    with timer("b"):
        pass
    assert timer.seconds["a"] >= 0.002 and set(timer.seconds) == {"a", "b"}


def test_bench_prints_json_for_each_case() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "videopose_ros.cli", "bench", "--configs", "cpu", "cpu_object", "--objects", "1", "2",
         "--repeats", "2", "--warmup", "0", "--json"],
        capture_output=True, text=True, check=True,
    )
    report = json.loads(out.stdout)
    assert [(r["config"], r["objects"]) for r in report["results"]] == [
        ("cpu", 1), ("cpu", 2), ("cpu_object", 1), ("cpu_object", 2)]
    for result in report["results"]:
        assert set(result["stages_ms"]) == set(STAGES)
        branch = result["config"] == "cpu_object"  # only that configuration has the object branch
        assert all(v > 0 for k, v in result["stages_ms"].items() if k != "object_branch" or branch)
        assert (result["stages_ms"]["object_branch"] > 0) == branch
        # stages run inside the timed step; medians of parts may exceed the median total slightly
        assert sum(result["stages_ms"].values()) <= 1.5 * result["total_ms"]
        assert abs(result["fps"] - 1000.0 / result["total_ms"]) < 0.01
        assert result["input"] == "320x240" and result["parameters"] > 1e6


def test_bench_names_a_bad_device_in_one_line() -> None:
    out = subprocess.run([sys.executable, "-m", "videopose_ros.cli", "bench", "--device", "gpu", "--configs", "cpu"],
                         capture_output=True, text=True)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("videopose bench: error: --device gpu")


def test_bench_backends_reports_each_case_with_its_ratio_to_eager_torch(tmp_path) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "videopose_ros.cli", "bench", "--backends", "torch", "torch:bfloat16",
         "--configs", "cpu", "--objects", "1", "3", "--repeats", "3", "--warmup", "1", "--json"],
        capture_output=True, text=True, check=True, env={**os.environ, "VIDEOPOSE_CACHE": str(tmp_path)},
    )
    rows = json.loads(out.stdout)["backends"]["results"]
    assert [(r["precision"], r["objects"]) for r in rows] == [
        ("float32", 1), ("float32", 3), ("bfloat16", 1), ("bfloat16", 3)]
    for row in rows:
        assert set(row["stages_ms"]) == set(ENGINE_STAGES) and row["p95_ms"] >= row["median_ms"] > 0
        assert sum(row["stages_ms"].values()) <= 1.5 * row["median_ms"]
        torch_median = next(r["median_ms"] for r in rows if r["precision"] == "float32"
                            and r["objects"] == row["objects"])
        assert abs(row["ratio_to_torch"] - torch_median / row["median_ms"]) < 0.01
    costs = json.loads(out.stdout)["backends"]["per_object"]
    assert [c["precision"] for c in costs] == ["float32", "bfloat16"]
    for cost in costs:
        one, three = (r["median_ms"] for r in rows if r["precision"] == cost["precision"])
        assert cost["per_object_ms"] == pytest.approx((three - one) / 2, abs=1e-3)


def test_backend_specs_are_checked() -> None:
    assert BackendSpec.parse("openvino:bfloat16") == BackendSpec("openvino", "bfloat16")
    assert BackendSpec.parse("onnxruntime").precision == "float32"
    with pytest.raises(ValueError, match="precision must be one of"):
        BackendSpec.parse("torch:float16")


class _SimulatedClock:
    """Time that passes only when slept or stepped through, so a schedule test is exact."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.now += seconds


class _TimedEngine:
    """An engine whose every step takes ``step_s`` of the clock; it records which frames it was given."""

    def __init__(self, clock: _SimulatedClock, step_s: float) -> None:
        self.clock, self.step_s, self.frames, self.timings = clock, step_s, [], {"dense": step_s}

    def reset(self) -> None:
        self.frames.clear()

    def step(self, frame: int) -> list:
        self.frames.append(frame)
        self.clock.sleep(self.step_s)
        return []


def test_the_paced_engine_takes_the_newest_due_frame_as_the_node_does() -> None:
    from bags.bench import _engine_pass

    clock = _SimulatedClock()
    engine = _TimedEngine(clock, 0.046)
    due_s = [0.020 * i for i in range(10)]  # a frame every 20 ms, a step of 46 ms
    stages: dict[str, list[float]] = {}
    paced = _engine_pass(engine, list(range(10)), due_s, stages, clock=clock, sleep=clock.sleep)
    # frame 0 ends at 46 ms, when frame 2 is the newest due; frame 2 ends at 92 (frame 4 due at 80),
    # frame 4 at 138 (frame 6), frame 6 at 184 (frame 9 due at 180)
    assert engine.frames == [0, 2, 4, 6, 9] and paced.skipped == 5
    expected = [46, 92 - 40, 138 - 80, 184 - 120, 230 - 180]  # due time -> poses, waiting included
    assert paced.latency_ms == pytest.approx(expected, abs=1e-6)
    assert stages == {"dense": pytest.approx([46.0] * 5)}
    # a step shorter than the frame interval: every frame, each started when it is due
    engine.step_s = 0.015
    clock.now = 7.0
    relaxed = _engine_pass(engine, list(range(10)), due_s, clock=clock, sleep=clock.sleep)
    assert engine.frames == list(range(10)) and relaxed.skipped == 0
    assert relaxed.latency_ms == pytest.approx([15.0] * 10) and clock.now == pytest.approx(7.0 + 0.18 + 0.015)
    engine.step_s = 0.046
    back_to_back = _engine_pass(engine, list(range(10)), None, clock=clock, sleep=clock.sleep)
    assert engine.frames == list(range(10)) and back_to_back.skipped == 0 and not back_to_back.latency_ms
    assert back_to_back.step_ms == pytest.approx([46.0] * 10)
