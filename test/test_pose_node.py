"""pose_node over real DDS (loopback, its own domain): outputs stamped with the image, the reset
service, and bad input that is logged and skipped while the node keeps publishing good frames;
bag time through ``use_sim_time``, and a clean exit on Ctrl-C."""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import torch

from videopose_ros.data.ycb_video import Frame, list_frames, load_classes, load_frame
from videopose_ros.dds import large_image_environment
from videopose_ros.inference.engine import PoseEstimator
from videopose_ros.inference.frames import EngineFrame, ExternalBox
from videopose_ros.model import ModelConfig, VideoPose
from videopose_ros.model.checkpoint import save_checkpoint

DOMAIN = 73
TINY = ModelConfig(input_height=96, input_width=128, width=0.125, embed_channels=8, decoder_channels=8,
                   memory_channels=8, fused_channels=16, head_width=32)
NS = "/cam1"
STARTUP_S = 180.0  # the longest wait for the node to announce itself


def _sent_boxes(frame: Frame) -> np.ndarray:
    """The detections the harness sends for a frame: its ground-truth boxes to pixel edges."""
    return frame.boxes + np.array([-0.5, -0.5, 0.5, 0.5])


def _translations(detections: object) -> dict[str, np.ndarray]:
    """Class name -> position of each object in a received Detection3DArray."""
    return {d.results[0].hypothesis.class_id: np.array([getattr(d.results[0].pose.pose.position, a) for a in "xyz"])
            for d in detections.detections}


def _engine_translations(engine: PoseEstimator, frame: Frame, classes: list[str], stamp: int) -> dict[str, np.ndarray]:
    """What the engine gives offline for a frame with the boxes the harness sends."""
    boxes = [ExternalBox(classes[c - 1], b) for c, b in zip(frame.class_ids, _sent_boxes(frame), strict=True)]
    return {p.class_name: p.translation
            for p in engine.step(EngineFrame(frame.rgb, frame.K, stamp / 1e9, frame.camera_pose, boxes))}


class Harness:
    """A test node that feeds the pose node and records what it publishes."""

    def __init__(self, root: Path, use_detections: bool) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Odometry
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import CameraInfo, Image
        from tf2_msgs.msg import TFMessage
        from vision_msgs.msg import Detection2DArray, Detection3DArray, LabelInfo

        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=DOMAIN)
        self.node = rclpy.create_node("pose_node_test", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        reliable = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_image = self.node.create_publisher(Image, f"{NS}/image", reliable)
        self.pub_info = self.node.create_publisher(CameraInfo, f"{NS}/camera_info", reliable)
        self.pub_odom = self.node.create_publisher(Odometry, f"{NS}/odom", reliable)
        self.pub_det = self.node.create_publisher(Detection2DArray, f"{NS}/detections", reliable)
        self.pub_depth = self.node.create_publisher(Image, f"{NS}/depth", reliable)
        from geometry_msgs.msg import PoseStamped
        from visualization_msgs.msg import MarkerArray

        self.got: dict[str, list] = {"detections": [], "tf": [], "diagnostics": [], "label_info": [], "markers": [],
                                     "per_class": []}
        prefix = f"{NS}/pose_node"
        self.classes = load_classes(root)
        self.frames = [load_frame(root, f, self.classes) for f in list_frames(root, "0000")]
        first_class = self.classes[self.frames[0].class_ids[0] - 1]  # outputs built while subscribed
        self.node.create_subscription(MarkerArray, f"{prefix}/markers", self.got["markers"].append, 50)
        self.node.create_subscription(PoseStamped, f"{prefix}/pose_{first_class}", self.got["per_class"].append, 50)
        self.node.create_subscription(Detection3DArray, f"{prefix}/detections", self.got["detections"].append, 50)
        self.node.create_subscription(TFMessage, "/tf", self.got["tf"].append, 50)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self.got["diagnostics"].append, 50)
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                             reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(LabelInfo, f"{prefix}/label_info", self.got["label_info"].append, latched)
        from std_srvs.srv import Trigger

        self.reset_client = self.node.create_client(Trigger, f"{prefix}/reset")
        from msg_adapters.types import RclpyTypes

        self.types = RclpyTypes()
        self.use_detections = use_detections

    def spin_until(self, done: Callable[[], bool], timeout: float = 20.0) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
            if done():
                return True
        return False

    def send(self, index: int, stamp_ns: int, encoding: str = "rgb8", info: bool = True, odom_nan: bool = False,
             info_size: tuple[int, int] | None = None, extra_class: str | None = None, odom: bool = True,
             partners_after_s: float | None = None) -> None:
        """Frame ``index`` at ``stamp_ns``: camera_info, odometry, detections, then the image; or,
        with ``partners_after_s``, the image first and the rest that long after (a slow detector)."""
        if partners_after_s is not None:
            self._send_image(index, stamp_ns, encoding)
            time.sleep(partners_after_s)
        self._send_partners(index, stamp_ns, info, odom_nan, info_size, extra_class, odom)
        if partners_after_s is None:
            self._send_image(index, stamp_ns, encoding)

    def _send_partners(self, index: int, stamp_ns: int, info: bool, odom_nan: bool,
                       info_size: tuple[int, int] | None, extra_class: str | None, odom: bool) -> None:
        from msg_adapters.detections import boxes_to_detection2d_array
        from msg_adapters.sensors import camera_pose_to_odometry, model_to_camera_info
        from msg_adapters.types import header

        frame = self.frames[index]
        h = header(self.types, stamp_ns, "camera_optical")
        height, width = frame.label.shape
        if info:
            w, hh = info_size or (width, height)
            self.pub_info.publish(model_to_camera_info(self.types, frame.K, w, hh, h))
        if odom:
            message = camera_pose_to_odometry(self.types, frame.camera_pose, header(self.types, stamp_ns, "world"),
                                              "cam")
            if odom_nan:
                message.pose.pose.position.x = float("nan")
            self.pub_odom.publish(message)
        if self.use_detections:
            names = [self.classes[c - 1] for c in frame.class_ids]
            boxes = _sent_boxes(frame)
            if extra_class:
                names.append(extra_class)
                boxes = np.vstack([boxes, [[5.0, 5.0, 40.0, 40.0]]])
            self.pub_det.publish(boxes_to_detection2d_array(self.types, h, names, boxes))

    def _send_image(self, index: int, stamp_ns: int, encoding: str) -> None:
        from msg_adapters.sensors import rgb_to_image
        from msg_adapters.types import header

        image = rgb_to_image(self.types, self.frames[index].rgb, header(self.types, stamp_ns, "camera_optical"))
        if encoding != "rgb8":
            image.encoding = encoding
        self.pub_image.publish(image)

    def outputs_at(self, stamp_ns: int) -> list:
        return [m for m in self.got["detections"] if m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == stamp_ns]

    def diagnostics(self) -> dict[str, str]:
        """The node's latest diagnostics values (zeros before the first arrives)."""
        if not self.got["diagnostics"]:
            return {"without_odometry": "0", "memory_resets": "0", "skipped": "0"}
        last = self.got["diagnostics"][-1].status[0]
        return {kv.key: kv.value for kv in last.values}

    def close(self) -> None:
        import rclpy

        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def _start_node(checkpoint: Path, log: Path, *params: str, default_backend: bool = False,
                namespace: str = NS) -> subprocess.Popen:
    """The node in its own process under ``namespace``; on torch (the reference the tests compare
    with) unless ``params`` name a backend or ``default_backend`` leaves the node's own default."""
    if not default_backend and not any(p.startswith("backend:=") for p in params):
        params = (*params, "-p", "backend:=torch")
    env = {**large_image_environment(), "ROS_DOMAIN_ID": str(DOMAIN), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
           "VIDEOPOSE_CACHE": str(checkpoint.parent / "cache"),
           "PYTHONUNBUFFERED": "1"}
    command = [sys.executable, "-m", "videopose_ros.pose_node", "--ros-args", "-r", f"__ns:={namespace}",
               "-p", f"checkpoint:={checkpoint}", "-p", "input_qos:=reliable", *params]
    return subprocess.Popen(command, env=env, stdout=log.open("w"), stderr=subprocess.STDOUT)


@pytest.fixture(scope="module")
def checkpoint(synthetic_root: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("node") / "tiny.pt"
    save_checkpoint(path, VideoPose(TINY), load_classes(synthetic_root))
    return path


def _run(checkpoint: Path, root: Path, tmp_path: Path, use_detections: bool, body: Callable[[Harness], None],
         *params: str, default_backend: bool = False) -> str:
    log = tmp_path / "node.log"
    proc = _start_node(checkpoint, log, "-p", f"use_detections:={str(use_detections).lower()}", *params,
                       default_backend=default_backend)
    harness = Harness(root, use_detections)
    try:
        # the node announces itself once loaded and warmed up; an ONNX backend's first use exports the
        # checkpoint first (39 s with an empty cache on a 2-core AVX-512 machine)
        assert harness.spin_until(lambda: bool(harness.got["label_info"]), timeout=STARTUP_S), log.read_text()
        body(harness)
        assert proc.poll() is None, log.read_text()  # still up after everything
    finally:
        harness.close()
        proc.terminate()
        proc.wait(timeout=20)
    assert proc.returncode in (0, -15), log.read_text()
    return log.read_text()


@pytest.mark.slow
def test_node_publishes_stamped_outputs_and_survives_bad_input(checkpoint: Path, synthetic_root: Path,
                                                               tmp_path: Path) -> None:
    second = 1_000_000_000

    def body(h: Harness) -> None:
        classes_sent = {h.classes[c - 1] for c in h.frames[0].class_ids}
        assert [c.class_name for c in h.got["label_info"][0].class_map][1:] == h.classes
        stamp = 5 * second
        h.spin_until(lambda: h.node.count_subscribers(f"{NS}/image") > 0 and
                     h.node.count_subscribers(f"{NS}/detections") > 0)
        h.send(0, 1 * second, info=False)  # no camera_info yet: held, then given up, never published
        h.send(0, stamp)
        assert h.spin_until(lambda: bool(h.outputs_at(stamp)))
        out = h.outputs_at(stamp)[0]
        assert out.header.frame_id == "camera_optical"
        assert {d.results[0].hypothesis.class_id for d in out.detections} == classes_sent
        assert h.spin_until(lambda: any(t.transforms and t.transforms[0].header.stamp.sec == 5 for t in h.got["tf"]))
        assert h.spin_until(lambda: any(m.markers and m.markers[0].header.stamp.sec == 5 for m in h.got["markers"]))
        assert h.spin_until(lambda: any(p.header.stamp.sec == 5 for p in h.got["per_class"]))
        # bad inputs: each is skipped, the next good frame is published
        bad = [dict(encoding="yuv422"), dict(info_size=(640, 480)), dict(odom_nan=True)]
        for i, kwargs in enumerate(bad, start=1):
            h.send(i % len(h.frames), stamp + i * second // 30, **kwargs)
        h.pub_image.publish(b"\x00\x01\x00\x00" + b"\xff" * 7)  # bytes that are no Image at all
        h.spin_until(lambda: bool(h.outputs_at(stamp + 3 * second // 30)), timeout=10)
        assert not h.outputs_at(stamp + second // 30) and not h.outputs_at(stamp + 2 * second // 30)
        assert h.outputs_at(stamp + 3 * second // 30)  # odometry NaN: published with identity motion
        good = stamp + 4 * second // 30
        h.send(4 % len(h.frames), good)
        assert h.spin_until(lambda: bool(h.outputs_at(good)))
        # odometry stops: frames are still published, the warp falls back to identity motion
        h.spin_until(lambda: bool(h.got["diagnostics"]), timeout=5)
        before = int(h.diagnostics()["without_odometry"])
        quiet = [stamp + (5 + i) * second // 30 for i in range(3)]
        for i, s in enumerate(quiet):
            h.send(i, s, odom=False)
            assert h.spin_until(lambda s=s: bool(h.outputs_at(s)))
        assert h.spin_until(lambda: int(h.diagnostics()["without_odometry"]) >= before + 3, timeout=5)
        # the stamp jumps back (a bag loop): memory resets, outputs continue
        back = 2 * second
        h.send(0, back)
        assert h.spin_until(lambda: bool(h.outputs_at(back)))
        assert h.spin_until(lambda: int(h.diagnostics()["memory_resets"]) >= 1, timeout=5)
        # at a bag loop the first image of the next pass may come before the last frame's partners:
        # that frame still pairs and is published
        last, first = 3 * second, 1 * second + second // 30
        h._send_image(1, last, "rgb8")
        h.send(0, first)
        assert h.spin_until(lambda: bool(h.outputs_at(first)))
        h._send_partners(1, last, info=True, odom_nan=False, info_size=None, extra_class=None, odom=True)
        assert h.spin_until(lambda: bool(h.outputs_at(last)))
        # a burst faster than inference: frames are skipped, none queue up, the newest is processed
        burst = [10 * second + i * 1_000_000 for i in range(30)]
        for i, s in enumerate(burst):
            h.send(i % len(h.frames), s)
        assert h.spin_until(lambda: bool(h.outputs_at(burst[-1])), timeout=30)
        assert h.spin_until(lambda: int(h.diagnostics()["skipped"]) > 0, timeout=5)
        from videopose_ros.pose_node import ENGINE_PARTS, NODE_STAGES

        stages = {k: float(v) for k, v in h.diagnostics().items() if k.startswith("stage_")}
        assert set(stages) == ({f"stage_{name}_ms" for name in NODE_STAGES}
                               | {f"stage_engine_{name}_ms" for name in ENGINE_PARTS})
        assert min(stages.values()) >= 0.0
        assert stages["stage_engine_ms"] < float(h.diagnostics()["latency_median_ms"])
        # external detections naming a class the model does not know: that one is left out
        odd = 15 * second
        h.send(0, odd, extra_class="999_unicorn")
        assert h.spin_until(lambda: bool(h.outputs_at(odd)))
        assert {d.results[0].hypothesis.class_id for d in h.outputs_at(odd)[0].detections} == classes_sent
        # the reset service: answered once the inference thread has cleared the memory, counted once
        seen = len(h.got["diagnostics"])  # two more, so that the latest was sent after frame `odd`
        assert h.spin_until(lambda: len(h.got["diagnostics"]) >= seen + 2, timeout=5)
        resets = int(h.diagnostics()["memory_resets"])
        assert h.reset_client.wait_for_service(timeout_sec=10)
        future = h.reset_client.call_async(__import__("std_srvs.srv", fromlist=["Trigger"]).Trigger.Request())
        assert h.spin_until(future.done) and future.result().success
        assert future.result().message == "memory cleared"
        after = odd + second // 30  # within max_gap_s of the last frame: no reset of its own
        h.send(0, after)
        assert h.spin_until(lambda: bool(h.outputs_at(after)))
        assert h.spin_until(lambda: int(h.diagnostics()["memory_resets"]) == resets + 1, timeout=5)
        assert not h.outputs_at(1 * second)

    log = _run(checkpoint, synthetic_root, tmp_path, True, body)
    assert "image at 1.000 s skipped: no camera_info" in log or "no camera_info" in log
    assert "unsupported image encoding 'yuv422'" in log
    assert "image rejected: not a serialized sensor_msgs/msg/Image" in log
    assert "unknown class '999_unicorn'" in log
    assert "camera_info says 640x480" in log
    assert "odometry rejected" in log


@pytest.mark.slow
def test_node_on_openvino_publishes_the_poses_of_eager_torch(checkpoint: Path, synthetic_root: Path,
                                                             tmp_path: Path) -> None:
    """The backend parameter: three frames with memory carried, against the engine offline; each
    image arrives 0.2 s before its camera_info and detections, as behind a slow detector, so that
    its dense stage runs before the frame is paired."""
    stamps = [(30 + i) * 1_000_000_000 // 30 for i in range(3)]
    received: dict[int, dict[str, np.ndarray]] = {}
    early_ms: list[float] = []

    def body(h: Harness) -> None:
        h.spin_until(lambda: h.node.count_subscribers(f"{NS}/detections") > 0)
        for i, stamp in enumerate(stamps):
            h.send(i, stamp, partners_after_s=0.2)
            assert h.spin_until(lambda s=stamp: bool(h.outputs_at(s)))
            received[stamp] = _translations(h.outputs_at(stamp)[0])
        assert h.spin_until(lambda: h.diagnostics().get("processed") == "3", timeout=5)
        early_ms.append(float(h.diagnostics()["stage_early_ms"]))

    _run(checkpoint, synthetic_root, tmp_path, True, body, "-p", "backend:=openvino", "-p", "precision:=float32")
    assert early_ms[0] > 0.0  # the dense stage ran while the frames waited for their partners
    classes = load_classes(synthetic_root)
    frames = [load_frame(synthetic_root, f, classes) for f in list_frames(synthetic_root, "0000")]
    engine = PoseEstimator.from_checkpoint(checkpoint, backend="torch")
    for i, stamp in enumerate(stamps):
        expected = _engine_translations(engine, frames[i], classes, stamp)
        assert received[stamp].keys() == expected.keys()
        for name, translation in expected.items():
            np.testing.assert_allclose(received[stamp][name], translation, atol=1e-4)


@pytest.mark.slow
def test_by_default_the_node_runs_the_backend_measured_fastest_on_this_cpu(checkpoint: Path, synthetic_root: Path,
                                                                          tmp_path: Path) -> None:
    """No backend parameter: OpenVINO bf16 on a CPU with bf16 hardware, onnxruntime float32 on one
    without (read here from /proc/cpuinfo), said in the log, with the poses of eager torch."""
    flags = set(Path("/proc/cpuinfo").read_text().split())
    bf16 = bool(flags & {"amx_bf16", "avx512_bf16"})
    stamp = 2 * 1_000_000_000
    received: dict[int, np.ndarray] = {}

    def body(h: Harness) -> None:
        h.spin_until(lambda: h.node.count_subscribers(f"{NS}/detections") > 0)
        h.send(0, stamp)
        assert h.spin_until(lambda: bool(h.outputs_at(stamp)))
        received.update(_translations(h.outputs_at(stamp)[0]))

    log = _run(checkpoint, synthetic_root, tmp_path, True, body, default_backend=True)
    assert ("with openvino in bfloat16 (the CPU has bf16 hardware" if bf16 else
            "with onnxruntime in float32 (the CPU has no bf16 hardware") in log
    classes = load_classes(synthetic_root)
    frame = load_frame(synthetic_root, list_frames(synthetic_root, "0000")[0], classes)
    expected = _engine_translations(PoseEstimator.from_checkpoint(checkpoint, backend="torch"), frame, classes, stamp)
    assert received.keys() == expected.keys()
    for name, translation in expected.items():  # bf16 keeps about 3 significant digits
        np.testing.assert_allclose(received[name], translation, atol=2e-2 if bf16 else 1e-4)


def test_a_bad_parameter_is_refused_with_a_clear_message(checkpoint: Path, tmp_path: Path) -> None:
    log = tmp_path / "bad.log"
    proc = _start_node(checkpoint, log, "-p", "input_qos:=fastest")
    assert proc.wait(timeout=60) == 2
    assert "input_qos must be sensor_data or reliable" in log.read_text()
    proc = _start_node(checkpoint, log, "-p", "backend:=tensorrt")
    assert proc.wait(timeout=60) == 2
    assert "parameter backend must be one of auto, torch, onnxruntime, openvino" in log.read_text()
    broken = tmp_path / "broken.pt"  # loaded on the inference thread; its error still ends the node at start
    broken.write_text("not a checkpoint")
    proc = _start_node(broken, log)
    assert proc.wait(timeout=60) == 2
    errors = [line for line in log.read_text().splitlines() if line.startswith("pose_node: error:")]
    assert len(errors) == 1 and f"{broken}: not a readable checkpoint" in errors[0]


@pytest.mark.slow
def test_node_runs_on_bag_time_and_stops_cleanly_on_ctrl_c(checkpoint: Path, synthetic_root: Path,
                                                          tmp_path: Path) -> None:
    """``use_sim_time``: /clock carries bag time (as ``videopose play --clock`` does), the outputs
    keep the images' stamps and /diagnostics is stamped with bag time, not wall time. Then SIGINT,
    as Ctrl-C sends: the node exits 0 without a traceback."""
    import signal

    from rosgraph_msgs.msg import Clock

    log = tmp_path / "node.log"
    proc = _start_node(checkpoint, log, "-p", "use_detections:=true", "-p", "use_sim_time:=true")
    h = Harness(synthetic_root, True)
    bag_start = 1000 * 1_000_000_000
    try:
        assert h.spin_until(lambda: bool(h.got["label_info"]), timeout=STARTUP_S), log.read_text()
        pub_clock = h.node.create_publisher(Clock, "/clock", 10)
        h.spin_until(lambda: min(h.node.count_subscribers("/clock"), h.node.count_subscribers(f"{NS}/detections")) > 0)
        clock_ns = bag_start

        def tick() -> None:  # bag time 0.2 s on
            nonlocal clock_ns
            clock_ns += 200_000_000
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = divmod(clock_ns, 1_000_000_000)
            pub_clock.publish(msg)

        stamps = [bag_start + i * 1_000_000_000 // 30 for i in range(3)]
        for i, stamp in enumerate(stamps):
            tick()
            h.send(i, stamp)
            assert h.spin_until(lambda s=stamp: bool(h.outputs_at(s)))
        seen = len(h.got["diagnostics"])
        deadline = time.monotonic() + 20
        while len(h.got["diagnostics"]) < seen + 2 and time.monotonic() < deadline:
            tick()
            h.spin_until(lambda: False, timeout=0.05)
        assert len(h.got["diagnostics"]) >= seen + 2, log.read_text()
        stamp = h.got["diagnostics"][-1].header.stamp
        assert bag_start <= stamp.sec * 1_000_000_000 + stamp.nanosec <= clock_ns  # bag time, not wall time
        assert proc.poll() is None, log.read_text()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0, log.read_text()
    finally:
        h.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=20)
    assert "Traceback" not in log.read_text(), log.read_text()


@pytest.mark.slow
def test_the_overlay_is_the_image_with_the_poses_drawn(checkpoint: Path, synthetic_root: Path, tmp_path: Path) -> None:
    """~/overlay (drawn only while subscribed): the input image's header and size, rgb8, equal to
    the image away from the objects and drawn over near them."""
    from sensor_msgs.msg import Image

    stamp = 3 * 1_000_000_000
    got: list = []

    def body(h: Harness) -> None:
        h.node.create_subscription(Image, f"{NS}/pose_node/overlay", got.append, 5)
        h.spin_until(lambda: min(h.node.count_publishers(f"{NS}/pose_node/overlay"),
                                 h.node.count_subscribers(f"{NS}/detections")) > 0)
        h.spin_until(lambda: False, timeout=0.5)  # the node learns of the new subscription
        h.send(0, stamp)
        assert h.spin_until(lambda: bool(got) and bool(h.outputs_at(stamp)))

    _run(checkpoint, synthetic_root, tmp_path, True, body)
    overlay = got[-1]
    assert overlay.header.stamp.sec * 1_000_000_000 + overlay.header.stamp.nanosec == stamp
    assert overlay.header.frame_id == "camera_optical" and overlay.encoding == "rgb8"
    classes = load_classes(synthetic_root)
    frame = load_frame(synthetic_root, list_frames(synthetic_root, "0000")[0], classes)
    assert (overlay.height, overlay.width) == frame.rgb.shape[:2]
    pixels = np.frombuffer(bytes(overlay.data), dtype=np.uint8).reshape(frame.rgb.shape)
    changed = np.any(pixels != frame.rgb, axis=2)
    assert changed.any()  # something was drawn
    x1, y1 = frame.boxes[:, :2].min(axis=0) - 60  # and only around the objects' boxes
    x2, y2 = frame.boxes[:, 2:].max(axis=0) + 60
    rows, cols = np.nonzero(changed)
    assert rows.min() >= y1 and rows.max() <= y2 and cols.min() >= x1 and cols.max() <= x2


@pytest.mark.slow
def test_two_cameras_are_two_nodes_each_on_its_own_remapped_inputs(checkpoint: Path, synthetic_root: Path,
                                                                   tmp_path: Path) -> None:
    """A second node under /cam2 whose inputs are remapped to a camera driver's names: each node
    answers its own camera's frame, on its own ~/detections, and not the other's."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import CameraInfo, Image
    from vision_msgs.msg import Detection2DArray, Detection3DArray, LabelInfo

    driver = "/driver2/color"
    remaps = [f"{name}:={driver}/{topic}" for name, topic in (
        ("image", "image_raw"), ("camera_info", "camera_info"), ("odom", "odom"), ("detections", "detections"))]
    log2 = tmp_path / "node2.log"
    second = _start_node(checkpoint, log2, "-p", "use_detections:=true",
                         *[arg for remap in remaps for arg in ("-r", remap)], namespace="/cam2")
    first_stamp, second_stamp = 4 * 1_000_000_000, 5 * 1_000_000_000
    second_outputs: list = []

    def body(h: Harness) -> None:
        from nav_msgs.msg import Odometry

        reliable = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                             reliability=ReliabilityPolicy.RELIABLE)
        ready: list = []
        h.node.create_subscription(LabelInfo, "/cam2/pose_node/label_info", ready.append, latched)
        h.node.create_subscription(Detection3DArray, "/cam2/pose_node/detections", second_outputs.append, 50)
        assert h.spin_until(lambda: bool(ready), timeout=STARTUP_S), log2.read_text()
        own = (h.pub_image, h.pub_info, h.pub_odom, h.pub_det)
        driver_publishers = tuple(h.node.create_publisher(cls, f"{driver}/{topic}", reliable) for cls, topic in (
            (Image, "image_raw"), (CameraInfo, "camera_info"), (Odometry, "odom"), (Detection2DArray, "detections")))
        h.spin_until(lambda: min(h.node.count_subscribers(f"{driver}/detections"),
                                 h.node.count_subscribers(f"{NS}/detections")) > 0)
        h.send(0, first_stamp)
        h.pub_image, h.pub_info, h.pub_odom, h.pub_det = driver_publishers
        h.send(1, second_stamp)
        h.pub_image, h.pub_info, h.pub_odom, h.pub_det = own
        assert h.spin_until(lambda: bool(h.outputs_at(first_stamp)) and bool(second_outputs))
        h.spin_until(lambda: False, timeout=0.5)  # time for a wrong answer to arrive too
        assert not h.outputs_at(second_stamp)  # the first camera's node did not take the second's frame

    try:
        _run(checkpoint, synthetic_root, tmp_path, True, body)
        assert [m.header.stamp.sec for m in second_outputs] == [5]  # the second camera's frame only
    finally:
        second.terminate()
        second.wait(timeout=20)
    assert second.returncode in (0, -15), log2.read_text()


@pytest.mark.slow
def test_parameters_choose_what_is_published(checkpoint: Path, synthetic_root: Path, tmp_path: Path) -> None:
    """``classes`` keeps only the named ones, ``per_class_topics`` and ``publish_tf`` off leave those
    topics unadvertised, and the default input QoS (sensor data, best effort) takes the frames."""
    classes = load_classes(synthetic_root)
    frame = load_frame(synthetic_root, list_frames(synthetic_root, "0000")[0], classes)
    present = [classes[c - 1] for c in frame.class_ids]
    assert len(present) >= 2  # so that keeping one leaves others out
    keep = present[0]
    stamp = 6 * 1_000_000_000
    names: list[set[str]] = []

    def body(h: Harness) -> None:
        h.spin_until(lambda: h.node.count_subscribers(f"{NS}/detections") > 0)
        h.send(0, stamp)
        assert h.spin_until(lambda: bool(h.outputs_at(stamp)))
        names.append({d.results[0].hypothesis.class_id for d in h.outputs_at(stamp)[0].detections})
        assert h.node.count_publishers("/tf") == 0
        assert h.node.count_publishers(f"{NS}/pose_node/pose_{keep}") == 0  # the harness subscribes to it

    _run(checkpoint, synthetic_root, tmp_path, True, body, "-p", f"classes:=[{keep}]", "-p", "per_class_topics:=false",
         "-p", "publish_tf:=false", "-p", "input_qos:=sensor_data")
    assert names == [{keep}]


def _depth_message(h: Harness, index: int, stamp_ns: int, case: str) -> object:
    """Frame ``index``'s depth as a message, well formed (16UC1 mm) or broken as ``case`` says."""
    from msg_adapters.sensors import metres_to_depth_image
    from msg_adapters.types import header

    depth = h.frames[index].depth
    stamp = header(h.types, stamp_ns, "camera_optical")
    if case == "small":  # another size than the colour image
        return metres_to_depth_image(h.types, depth[::2, ::2].copy(), stamp)
    if case == "nan":
        msg = metres_to_depth_image(h.types, depth, stamp)
        msg.encoding, msg.step = "32FC1", 4 * depth.shape[1]
        msg.data = np.full(depth.shape, np.nan, dtype="<f4").tobytes()
        return msg
    msg = metres_to_depth_image(h.types, np.zeros_like(depth) if case == "zeros" else depth, stamp)
    if case == "encoding":
        msg.encoding = "rgb8"
    if case == "truncated":
        msg.data = bytes(msg.data)[: len(msg.data) // 3]
    return msg


@pytest.mark.slow
def test_node_with_depth_answers_every_frame_whatever_the_depth(checkpoint: Path, synthetic_root: Path,
                                                               tmp_path: Path) -> None:
    """use_depth on: a good depth image moves the estimate (depth_measured counts it), and each bad
    one (wrong encoding, truncated, another size, all NaN, all zeros, none with the stamp) leaves the
    frame answered with its RGB estimate and a warning that says why. Every result carries a 6 x 6
    covariance, symmetric, positive definite, never all zero."""
    second = 1_000_000_000
    cases = ["good", "encoding", "truncated", "small", "nan", "zeros", "missing", "good"]

    def body(h: Harness) -> None:
        h.spin_until(lambda: h.node.count_subscribers(f"{NS}/depth") > 0)
        for i, case in enumerate(cases):
            stamp = 5 * second + i * second // 30
            if case != "missing":
                h.pub_depth.publish(_depth_message(h, i % len(h.frames), stamp, case))
            h.send(i % len(h.frames), stamp)
            assert h.spin_until(lambda s=stamp: bool(h.outputs_at(s))), case
            for detection in h.outputs_at(stamp)[0].detections:
                covariance = np.asarray(detection.results[0].pose.covariance).reshape(6, 6)
                assert np.any(covariance != 0) and np.allclose(covariance, covariance.T)
                assert np.all(np.linalg.eigvalsh(covariance) > 0), case
        # the two good frames hold 12 objects; a small or hidden one may lack depth pixels of its own
        wanted = len(h.frames[0].class_ids)
        assert h.spin_until(lambda: int(h.diagnostics().get("depth_measured", 0)) >= wanted, timeout=5)

    log = _run(checkpoint, synthetic_root, tmp_path, True, body, "-p", "use_depth:=true")
    assert "depth image rejected: unsupported depth encoding 'rgb8'" in log
    assert "depth image rejected:" in log and "data bytes" in log
    assert "not registered to it" in log
    assert "too few depth pixels" in log
    assert "no depth image within" in log
