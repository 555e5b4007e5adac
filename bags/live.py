"""``videopose replay --live``: the bag played over DDS into a ``pose_node`` process, its outputs
collected and scored like the offline replay, optionally recorded with the input images into an
MCAP bag for Foxglove."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bags import topics
from bags.player import play
from bags.reader import BagError, gt_class_boxes, read_frames
from bags.replay import models_root
from msg_adapters.detections import detection3d_array_to_poses
from msg_adapters.types import stamp_ns
from videopose_ros.data.ycb_video import load_model_points
from videopose_ros.dds import large_image_environment, use_large_image_transport
from videopose_ros.evaluate import EvalResult, GroundTruth, LabelIoU, score_frame
from videopose_ros.geometry import matrix_to_quat, project
from videopose_ros.inference.frames import ObjectPose
from videopose_ros.metrics import ResultsTable

NODE = "pose_node"
POSE_NODE_MODULE = "videopose_ros.pose_node"
ECHO_NODE_MODULE = "bags.echo_node"  # the transport floor: same topics, no inference
STARTUP_S = 300.0  # the longest wait for the node to announce itself (an ONNX backend's first use exports: 45 s)
QUIET_S = 15.0  # the longest wait, after playback, for outputs still in inference
SETTLE_S = 0.5  # diagnostics count as final once sent this long after the last image was played
DIAGNOSTICS_S = 2.5  # pose_node publishes /diagnostics every second: the longest wait for the next one
EXIT_S = 20.0  # the longest wait for the node to exit after SIGTERM before it is killed
RECORDED = {  # topic -> type of what --record keeps
    topics.COLOR: "sensor_msgs/msg/Image",
    topics.CAMERA_INFO: "sensor_msgs/msg/CameraInfo",
    topics.GT_MARKERS: "visualization_msgs/msg/MarkerArray",
    f"/{NODE}/detections": "vision_msgs/msg/Detection3DArray",
    f"/{NODE}/markers": "visualization_msgs/msg/MarkerArray",
    "/tf": "tf2_msgs/msg/TFMessage",
}


@dataclass
class LiveRun:
    outputs: dict[int, list] = field(default_factory=dict)  # image stamp -> LabelledPose list
    received_at: dict[int, float] = field(default_factory=dict)  # stamp -> time.monotonic() of the output
    recorded: list[tuple[str, int, bytes]] = field(default_factory=list)
    # for latencies, image stamp -> system clock (ns; DDS stamps its samples with it) when:
    played_ns: dict[int, int] = field(default_factory=dict)  # the player was about to publish the image
    published_ns: dict[int, int] = field(default_factory=dict)  # the node wrote its output (DDS source time)
    delivered_ns: dict[int, int] = field(default_factory=dict)  # the output arrived here
    diagnostics: dict[str, str] = field(default_factory=dict)  # the node's latest /diagnostics values
    diagnostics_at: float = 0.0  # wall time they arrived

    def accounted_since(self, since: float) -> bool:
        """Whether diagnostics that arrived after ``since`` account for every image the node
        received and every processed frame's output has arrived here."""
        return self.diagnostics_at > since and diagnostics_account_for(self.diagnostics, len(self.outputs))


def diagnostics_account_for(diagnostics: Mapping[str, str], outputs: int) -> bool:
    """Whether pose_node's /diagnostics values account for every image it received (processed,
    skipped or rejected, none in flight) with ``outputs`` (outputs arrived) covering the processed."""
    try:
        counts = {k: int(diagnostics[k]) for k in ("received", "processed", "skipped", "rejected")}
    except (KeyError, ValueError):
        return False
    return (counts["received"] == counts["processed"] + counts["skipped"] + counts["rejected"]
            and outputs >= counts["processed"])


def node_inputs(boxes: str, depth: bool = False) -> list[str]:
    """The bag topics that the node takes: images, camera_info, odometry, the ground-truth boxes
    as detections when ``boxes`` is "gt", and the depth images when the node uses them. Only these
    are played: a depth image the node never reads would cost the player a 600 KB publish between
    each colour image and its boxes."""
    return ([topics.COLOR, topics.CAMERA_INFO, topics.ODOM] + ([topics.GT_BOXES] if boxes == "gt" else [])
            + ([topics.DEPTH] if depth else []))


def start_node(checkpoint: str | Path | None, boxes: str, log: Path,
               parameters: Mapping[str, object] | None = None, module: str = POSE_NODE_MODULE) -> subprocess.Popen:
    """``pose_node`` (or another node ``module`` with its interface) in its own process, its inputs
    remapped to the bag's topics, with these extra node ``parameters`` (e.g. the backend)."""
    extra = [arg for name, value in (parameters or {}).items() for arg in ("-p", f"{name}:={value}")]
    command = [sys.executable, "-m", module, "--ros-args",
               "-r", f"image:={topics.COLOR}", "-r", f"camera_info:={topics.CAMERA_INFO}", "-r", f"odom:={topics.ODOM}",
               "-r", f"depth:={topics.DEPTH}",
               "-p", "input_qos:=reliable", "-p", f"use_detections:={'true' if boxes == 'gt' else 'false'}", *extra]
    if boxes == "gt":
        command += ["-r", f"detections:={topics.GT_BOXES}"]
    if checkpoint:
        command += ["-p", f"checkpoint:={Path(checkpoint).resolve()}"]
    env = {**large_image_environment(), "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen(command, stdout=log.open("w"), stderr=subprocess.STDOUT, env=env)


def run_live(bag: str | Path, checkpoint: str | Path | None, boxes: str = "gt", rate: float = 1.0,
             record: bool = False, log: Path | None = None, startup_s: float = STARTUP_S,
             parameters: Mapping[str, object] | None = None, module: str = POSE_NODE_MODULE,
             preload: bool = False, lockstep: bool = False) -> LiveRun:
    """Play ``bag`` into a fresh node (``module``, with these extra node ``parameters``) and collect
    what it publishes; ``preload``: the player reads the bag before playback (``bags.player.play``);
    ``lockstep``: each image waits until the node has answered the one before (or its diagnostics
    count that one skipped or rejected), so that a loaded machine makes the run slower, not
    different: the node then has no newer frame to prefer over a late one."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from vision_msgs.msg import Detection3DArray, LabelInfo

    log = log or Path(os.devnull)
    use_large_image_transport()  # this process plays the images
    node_proc = start_node(checkpoint, boxes, log, parameters, module)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("videopose_live_replay", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    run = LiveRun()
    ready = threading.Event()
    stop = threading.Event()

    def on_detections(raw: bytes, info: dict) -> None:
        delivered = time.time_ns()
        msg = deserialize_message(raw, Detection3DArray)
        stamp = stamp_ns(msg.header)
        run.outputs[stamp] = detection3d_array_to_poses(msg)
        run.received_at[stamp] = time.monotonic()
        run.published_ns[stamp], run.delivered_ns[stamp] = info["source_timestamp"], delivered
        if record:
            run.recorded.append((f"/{NODE}/detections", stamp, raw))

    def keep(topic: str, cls: type):
        def callback(raw: bytes) -> None:
            msg = deserialize_message(raw, cls)
            headers = [msg.header] if hasattr(msg, "header") else [
                m.header for m in getattr(msg, "markers", getattr(msg, "transforms", []))]
            if headers:
                run.recorded.append((topic, stamp_ns(headers[0]), raw))
        return callback

    def spin() -> None:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    reliable = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(Detection3DArray, f"/{NODE}/detections", on_detections, reliable, raw=True)
    node.create_subscription(LabelInfo, f"/{NODE}/label_info", lambda _: ready.set(), latched)

    def on_diagnostics(msg: DiagnosticArray) -> None:
        values = {kv.key: kv.value for s in msg.status if NODE in s.name for kv in s.values}
        if values:
            run.diagnostics, run.diagnostics_at = values, time.monotonic()

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 10)
    if record:
        from importlib import import_module

        for topic, msgtype in RECORDED.items():
            if topic == f"/{NODE}/detections":
                continue
            package, kind, name = msgtype.split("/")
            cls = getattr(import_module(f"{package}.{kind}"), name)
            node.create_subscription(cls, topic, keep(topic, cls), reliable, raw=True)
    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    try:
        deadline = time.monotonic() + startup_s
        while not ready.is_set():
            if node_proc.poll() is not None or time.monotonic() > deadline:
                raise BagError(f"pose_node did not start (see {log})")
            time.sleep(0.1)
        player = rclpy.create_node("videopose_live_player", context=context)
        def before_publish(topic: str, timestamp: int) -> None:
            if topic == topics.COLOR:
                if lockstep and run.played_ns:
                    wait_for_answer(run, max(run.played_ns), len(run.played_ns))
                run.played_ns[timestamp] = time.time_ns()

        inputs = node_inputs(boxes, str((parameters or {}).get("use_depth", False)).lower() == "true")
        played_topics = inputs + ([topics.GT_MARKERS] if record else [])  # and what the recording keeps
        play(bag, player, rate=rate, before_publish=before_publish, wait_for=inputs, topics=played_topics,
             preload=preload)
        played = time.monotonic()
        expected = sum(1 for _ in read_frames(bag))
        # the last frames may still be in inference; skipped ones never give an output, so the
        # wait ends once fresh diagnostics account for every image (or the quiet time is up)
        while (len(run.outputs) < expected and not run.accounted_since(played + SETTLE_S)
               and time.monotonic() < played + QUIET_S):
            time.sleep(0.05)
        last_output = max(run.received_at.values(), default=played)
        covered_by = min(last_output + DIAGNOSTICS_S, played + QUIET_S)
        while run.diagnostics_at <= last_output and time.monotonic() < covered_by:
            time.sleep(0.05)  # diagnostics that cover the last output (none may have arrived yet)
        player.destroy_node()
    finally:
        stop.set()
        spinner.join(timeout=5)
        node.destroy_node()
        rclpy.shutdown(context=context)
        if not stop_node(node_proc):
            print(f"videopose: {module} did not exit {EXIT_S:.0f} s after SIGTERM and was killed (see {log})",
                  file=sys.stderr)
    return run


def stop_node(process: subprocess.Popen, timeout_s: float = EXIT_S) -> bool:
    """SIGTERM the node and wait for it; one still running ``timeout_s`` later is killed, so that a
    node hung in its DDS shutdown cannot end a measurement with a traceback. True if it exited."""
    process.terminate()
    try:
        process.wait(timeout=timeout_s)
        return True
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
        return False


def wait_for_answer(run: LiveRun, stamp: int, images: int, timeout_s: float = QUIET_S) -> bool:
    """Wait until the node's output for image ``stamp`` has arrived, or diagnostics sent after it
    was played count ``images`` images received and none in flight (it was skipped or rejected);
    False when ``timeout_s`` passed first."""
    since = time.monotonic()
    deadline = since + timeout_s
    while time.monotonic() < deadline:
        if stamp in run.outputs:
            return True
        if (run.diagnostics_at > since and diagnostics_account_for(run.diagnostics, len(run.outputs))
                and int(run.diagnostics["received"]) >= images):
            return True
        time.sleep(0.005)
    return False


def latency_summary(run: LiveRun) -> dict[str, float]:
    """Latency from the image's publication (the moment before the player published it, when a
    camera driver stamps an image) to the node's publication of its poses (the DDS source
    timestamp of ``~/detections``), median and p95 in ms; the same to the poses' arrival in this
    process ("delivered", one DDS hop more); and the node's output rate (frames/s)."""
    stamps = sorted(s for s in run.outputs if s in run.played_ns and s in run.published_ns)
    if not stamps:
        return {"outputs": 0}
    played = np.array([run.played_ns[s] for s in stamps], dtype=np.int64)
    published = np.array([run.published_ns[s] for s in stamps], dtype=np.int64)
    delivered = np.array([run.delivered_ns[s] for s in stamps], dtype=np.int64)
    latency, delivery = (published - played) / 1e6, (delivered - played) / 1e6
    span = (published[-1] - published[0]) / 1e9
    return {"outputs": len(stamps), "latency_median_ms": float(np.median(latency)),
            "latency_p95_ms": float(np.percentile(latency, 95)),
            "delivered_latency_median_ms": float(np.median(delivery)),
            "delivered_latency_p95_ms": float(np.percentile(delivery, 95)),
            "output_frames_per_s": (len(stamps) - 1) / span if span > 0 else 0.0}


def _as_object_poses(labelled: list, truth: GroundTruth, K: np.ndarray, classes: list[str]) -> list[ObjectPose]:
    """Node outputs as engine poses; each takes the box of the ground-truth object of its class
    nearest to its projected centre (outputs carry no 2D box), so that scoring pairs them."""
    index = {name: i + 1 for i, name in enumerate(classes)}
    out = []
    for track, item in enumerate(labelled):
        class_id = index.get(item.class_name)
        if class_id is None:
            continue
        same = np.flatnonzero(truth.class_ids == class_id)
        if len(same) == 0:
            box = np.array([0.0, 0.0, 0.0, 0.0])
        else:
            centre = project(item.matrix[:3, 3][None], K)[0]
            mids = 0.5 * (truth.boxes[same, :2] + truth.boxes[same, 2:])
            box = truth.boxes[same[int(np.argmin(np.linalg.norm(mids - centre, axis=1)))]]
        R = item.matrix[:3, :3]
        out.append(ObjectPose(class_id, item.class_name, track, R, matrix_to_quat(R), item.matrix[:3, 3], box,
                              item.score))
    return out


def score_live(bag: str | Path, run: LiveRun, classes: list[str], models: str | Path | None = None) -> dict:
    """The table of the node's outputs against the bag's ground truth; a frame the node gave no
    output for (skipped) counts every object as a miss."""
    root = models_root([bag], models)
    points = {name: load_model_points(root, name) for name in classes}
    result = EvalResult(ResultsTable(classes), LabelIoU(), boxes="live")
    missing = 0
    for frame in read_frames(bag):
        truth = GroundTruth(*gt_class_boxes(frame, classes))
        labelled = run.outputs.get(frame.stamp_ns)
        if labelled is None:
            missing += 1
        estimates = _as_object_poses(labelled or [], truth, frame.frame.K, classes)
        score_frame(result, truth, estimates, None, None, classes, points)
        result.frames_run += 1
    report = result.to_dict()
    report["frames_without_output"] = missing
    report["node"] = dict(run.diagnostics)
    return report


def write_recording(path: str | Path, run: LiveRun) -> Path:
    """The inputs and the node's outputs in one MCAP (rosbag2) for Foxglove."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from msg_adapters.typestore import bag_typestore

    path = Path(path)
    folder = path.with_suffix("") if path.suffix == ".mcap" else path
    store = bag_typestore()
    with Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connections = {t: writer.add_connection(t, m, typestore=store) for t, m in RECORDED.items()}
        for topic, stamp, raw in sorted(run.recorded, key=lambda r: r[1]):
            writer.write(connections[topic], stamp, raw)
    return folder
