"""The bag player and live replay over DDS: recorded timing, /clock, looping over chosen topics,
and a live table that agrees with the offline replay of the same bag."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from rosbags.highlevel import AnyReader

from bags import topics
from bags.bench import bench_node
from bags.convert import convert_sequence
from bags.live import LiveRun, latency_summary, run_live, score_live, stop_node, wait_for_answer, write_recording
from bags.player import play
from bags.reader import read_frames
from bags.replay import replay
from msg_adapters.typestore import bag_typestore
from videopose_ros.data.ycb_video import load_classes
from videopose_ros.inference.engine import PoseEstimator
from videopose_ros.model import ModelConfig, VideoPose
from videopose_ros.model.checkpoint import save_checkpoint

TINY = ModelConfig(input_height=96, input_width=128, width=0.125, embed_channels=8, decoder_channels=8,
                   memory_channels=8, fused_channels=16, head_width=32)


@pytest.fixture()
def domain(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROS_DOMAIN_ID", "74")
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


@pytest.fixture(scope="module")
def bag(synthetic_root: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return convert_sequence(synthetic_root, "0001", tmp_path_factory.mktemp("livebags"))


@pytest.mark.parametrize("preload", [False, True])
def test_player_keeps_the_recorded_timing_and_publishes_clock(bag: Path, domain: None, preload: bool) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Image

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        listener = rclpy.create_node("player_listener", context=context)
        arrivals: list[tuple[float, int]] = []
        clocks: list[int] = []
        pixels: list[bytes] = []
        listener.create_subscription(Image, topics.COLOR, lambda m: (arrivals.append(
            (time.monotonic(), m.header.stamp.sec * 10**9 + m.header.stamp.nanosec)), pixels.append(bytes(m.data))), 50)
        listener.create_subscription(Clock, "/clock",
                                     lambda m: clocks.append(m.clock.sec * 10**9 + m.clock.nanosec), 500)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(listener)
        stop = threading.Event()

        def spin() -> None:
            while not stop.is_set():
                executor.spin_once(timeout_sec=0.02)

        spinner = threading.Thread(target=spin)
        spinner.start()
        player = rclpy.create_node("player", context=context)
        sent = play(bag, player, rate=0.5, clock=True, preload=preload)
        time.sleep(0.5)
        stop.set()
        spinner.join()
    finally:
        rclpy.shutdown(context=context)
    frames = list(read_frames(bag))
    assert sent == len(frames) * len(topics.TYPES)
    assert [s for _, s in arrivals] == [f.stamp_ns for f in frames]
    assert pixels == [f.frame.rgb.tobytes() for f in frames]  # the bag's images, byte for byte
    gaps = np.diff([t for t, _ in arrivals])
    np.testing.assert_allclose(gaps, (1 / 30) / 0.5, atol=0.03)  # recorded 30 Hz, played at half speed
    assert set(clocks) == {f.stamp_ns for f in frames}


def test_player_loops_the_chosen_topics_until_stopped_and_names_missing_ones(bag: Path, domain: None) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import CameraInfo, Image

    from bags.reader import BagError

    context = rclpy.Context()
    rclpy.init(context=context)
    frames = list(read_frames(bag))
    try:
        listener = rclpy.create_node("loop_listener", context=context)
        images: list[int] = []
        infos: list[int] = []
        stop = threading.Event()

        def on_image(m: Image) -> None:
            images.append(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec)
            if len(images) >= 2 * len(frames) + 1:  # two passes and the start of a third
                stop.set()

        listener.create_subscription(Image, topics.COLOR, on_image, 50)
        listener.create_subscription(CameraInfo, topics.CAMERA_INFO, lambda m: infos.append(1), 50)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(listener)
        player = rclpy.create_node("loop_player", context=context)
        sent: list[int] = []
        playing = threading.Thread(target=lambda: sent.append(
            play(bag, player, rate=1.0, loop=True, topics=[topics.COLOR], stop=stop, wait_for=[topics.COLOR])))
        playing.start()
        deadline = time.monotonic() + 30
        while playing.is_alive() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.02)
        stop.set()
        playing.join(timeout=5)
        with pytest.raises(BagError, match=r"no topics \['/nothing/here'\]"):
            play(bag, player, topics=["/nothing/here"])
    finally:
        rclpy.shutdown(context=context)
    stamps = [f.stamp_ns for f in frames]
    assert images[:2 * len(frames) + 1] == stamps + stamps + stamps[:1]  # in order, pass after pass
    assert not infos and sent and sent[0] >= 2 * len(frames) + 1  # only the chosen topic, until stopped


def _tiny_checkpoint(root: Path, path: Path) -> Path:
    torch.manual_seed(0)
    model = VideoPose(TINY)
    torch.nn.init.normal_(model.heads.rot_out.weight, std=0.3)
    save_checkpoint(path, model, load_classes(root))
    return path


def test_a_live_run_ends_once_the_diagnostics_account_for_every_image() -> None:
    run = LiveRun(outputs={1: [], 2: []})
    run.diagnostics = {"received": "3", "processed": "2", "skipped": "1", "rejected": "0"}
    run.diagnostics_at = 10.0
    assert run.accounted_since(9.0)
    assert not run.accounted_since(10.0)  # sent before playback ended: images may still come
    run.diagnostics["processed"] = "1"
    assert not run.accounted_since(9.0)  # 3 received, 2 accounted for: one is still in inference
    run.diagnostics.update(processed="3", skipped="0")
    assert not run.accounted_since(9.0)  # 3 published, 2 arrived here: one is still on its way
    run.diagnostics = {}
    assert not run.accounted_since(9.0)  # a node without diagnostics


def test_lockstep_waits_for_the_answer_to_the_image_before() -> None:
    run = LiveRun(outputs={1: []})

    def answer_later() -> None:
        time.sleep(0.2)
        run.outputs[2] = []

    threading.Thread(target=answer_later).start()
    start = time.monotonic()
    assert wait_for_answer(run, 2, images=2, timeout_s=10.0)
    assert time.monotonic() - start >= 0.2  # it waited for the output, not for the timeout
    # image 3 is skipped: fresh diagnostics that account for 3 received images release the wait
    threading.Timer(0.1, lambda: (run.diagnostics.update(received="3", processed="2", skipped="1", rejected="0"),
                                  setattr(run, "diagnostics_at", time.monotonic()))).start()
    assert wait_for_answer(run, 3, images=3, timeout_s=10.0)
    # diagnostics that have not yet counted image 4 keep it waiting until the timeout
    assert not wait_for_answer(run, 4, images=4, timeout_s=0.3)


def test_a_node_that_ignores_sigterm_is_killed_not_waited_on_forever() -> None:
    stubborn = subprocess.Popen([sys.executable, "-c", "import signal, time; "
                                 "signal.signal(signal.SIGTERM, signal.SIG_IGN); print(flush=True); time.sleep(60)"],
                                stdout=subprocess.PIPE)
    with stubborn.stdout:
        stubborn.stdout.readline()  # its handler is set
    assert not stop_node(stubborn, timeout_s=0.5)
    assert stubborn.returncode == -9  # SIGKILL
    polite = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    assert stop_node(polite, timeout_s=10) and polite.returncode == -15  # SIGTERM


def test_latency_is_measured_from_image_publication_to_pose_publication_and_to_delivery() -> None:
    ms = 1_000_000
    played = {stamp: 10_000 * ms + stamp * 33 * ms for stamp in range(5)}  # 30 Hz
    run = LiveRun(outputs={s: [] for s in range(5)}, played_ns=played,
                  published_ns={s: t + (20 + s) * ms for s, t in played.items()},
                  delivered_ns={s: t + (21 + 2 * s) * ms for s, t in played.items()})
    del run.outputs[4]  # a skipped frame: no output, no latency
    summary = latency_summary(run)
    assert summary["outputs"] == 4
    assert summary["latency_median_ms"] == pytest.approx(np.median([20, 21, 22, 23]))
    assert summary["latency_p95_ms"] == pytest.approx(np.percentile([20, 21, 22, 23], 95))
    assert summary["delivered_latency_median_ms"] == pytest.approx(np.median([21, 23, 25, 27]))
    published = [played[s] / ms + 20 + s for s in range(4)]
    assert summary["output_frames_per_s"] == pytest.approx(3 / ((published[-1] - published[0]) / 1000))
    assert latency_summary(LiveRun()) == {"outputs": 0}


@pytest.mark.slow
def test_bench_node_reports_the_node_its_transport_floor_and_the_engine(bag: Path, synthetic_root: Path,
                                                                        tmp_path: Path, domain: None) -> None:
    checkpoint = _tiny_checkpoint(synthetic_root, tmp_path / "tiny.pt")
    report = bench_node(bag, checkpoint, rate=0.5)
    frames = len(list(read_frames(bag)))
    assert report["frames"] == frames and report["input_rate_hz"] == pytest.approx(15.0, rel=0.01)
    assert report["transport_floor"]["outputs"] == frames  # the echo node answers every image
    assert report["node"]["outputs"] + int(report["node_skipped"]) == frames  # published or counted as skipped
    from videopose_ros.pose_node import ENGINE_PARTS, NODE_STAGES

    assert set(report["node_stages_median_ms"]) == set(NODE_STAGES) | {f"engine_{name}" for name in ENGINE_PARTS}
    latency, paced = report["node"]["latency_median_ms"], report["engine_paced_latency_median_ms"]
    assert paced >= report["engine_paced_median_ms"] * 0.99  # the paced latency holds the step time
    assert report["latency_over_paced_engine"] == pytest.approx(latency / paced - 1.0, abs=2e-3)
    assert report["floor_over_paced_engine"] == pytest.approx(
        report["transport_floor"]["latency_median_ms"] / paced, abs=2e-3)


@pytest.mark.slow
def test_live_replay_agrees_with_offline_replay(bag: Path, synthetic_root: Path, tmp_path: Path, domain: None) -> None:
    checkpoint = _tiny_checkpoint(synthetic_root, tmp_path / "tiny.pt")
    classes = load_classes(synthetic_root)
    # the node on eager torch float32 like the offline replay (its default, auto, may pick OpenVINO bf16)
    # lockstep: played at 5x real time, the node would drop late frames for newer ones (by design);
    # each image waits for the answer to the one before, so every frame is answered as offline
    run = run_live(bag, checkpoint, boxes="gt", rate=5.0, record=True, log=tmp_path / "node.log",
                   parameters={"backend": "torch", "precision": "float32"}, lockstep=True)
    live = score_live(bag, run, classes)
    offline = replay([bag], PoseEstimator.from_checkpoint(checkpoint), boxes="gt", progress=False)
    assert live["frames_without_output"] == 0, (tmp_path / "node.log").read_text()
    for column in ("ADD", "ADD-S", "ADD(-S)", "<2cm", "count"):
        assert live["ALL"][column] == pytest.approx(offline["ALL"][column], abs=1e-3), column
    summary = latency_summary(run)
    assert summary["outputs"] == len(list(read_frames(bag))) and summary["latency_median_ms"] > 0
    # DDS stamps a sample with the system clock when written, so it was published before it arrived
    assert all(run.played_ns[s] < run.published_ns[s] <= run.delivered_ns[s] for s in run.outputs)
    recording = write_recording(tmp_path / "run.mcap", run)
    with AnyReader([recording], default_typestore=bag_typestore()) as reader:
        recorded = {c.topic for c in reader.connections}
    assert {topics.COLOR, "/pose_node/detections", "/pose_node/markers", "/tf"} <= recorded
    assert os.path.getsize(next(recording.glob("*.mcap"))) > 10_000
    # what Foxglove reads: the schemas in the file decode every message (mcap's own ROS 2 decoder)
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    decoded: dict[str, list] = {}
    with next(recording.glob("*.mcap")).open("rb") as handle:
        for schema, channel, _, message in make_reader(handle, decoder_factories=[DecoderFactory()]
                                                       ).iter_decoded_messages():
            decoded.setdefault(channel.topic, []).append((schema.name, message))
    assert {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in decoded["/pose_node/detections"]} == set(
        run.outputs)
    assert {name for name, _ in decoded["/pose_node/markers"]} == {"visualization_msgs/msg/MarkerArray"}
    assert any(m.markers for _, m in decoded["/pose_node/markers"]) and any(m.transforms for _, m in decoded["/tf"])
    assert len(decoded[topics.COLOR]) == len(list(read_frames(bag)))
