"""``pose_node``: the ROS 2 node around the streaming engine (thin glue: parameters, topics,
pairing of inputs by stamp, a worker thread, publishing). All conversion is in ``msg_adapters``,
all inference in ``engine``.

Inputs: ``image``, ``camera_info``, ``odom`` and optionally ``detections`` and ``depth`` (with
``use_depth``; looked up by stamp when the frame is run, never waited for long: a frame without
its depth image keeps the RGB estimate); outputs under the
node's name (``~/detections``, ``~/poses``, ``~/pose_<class>``, ``~/markers``, ``~/label_info``,
``~/overlay``), ``/tf`` and ``/diagnostics``; ``~/reset`` clears the memory. Inference runs on one
worker thread with a one-frame slot: the newest frame replaces one still waiting, and the
replaced one is counted as skipped, so callbacks never block and nothing queues without bound.
An arriving image's dense stage starts at once on a thread of its own (``encode_early``), before
its camera_info and detections have come and been paired, and beside the previous frame's
per-object stage (``inference.early_encoder``).
"""

from __future__ import annotations

import statistics
import sys
import threading
import time
from collections import OrderedDict, deque
from dataclasses import dataclass

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseArray, PoseStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.serialization import serialize_message
from sensor_msgs.msg import CameraInfo, Image
from std_srvs.srv import Trigger
from tf2_msgs.msg import TFMessage
from vision_msgs.msg import Detection2DArray, Detection3DArray, LabelInfo
from visualization_msgs.msg import MarkerArray

from msg_adapters.detections import (
    detection2d_array_to_boxes,
    label_info,
    pose_to_pose_stamped,
    poses_to_detection3d_array,
    poses_to_marker_array,
    poses_to_pose_array,
    poses_to_tf_message,
)
from msg_adapters.sensors import (
    MessageError,
    camera_info_to_model,
    check_image_matches,
    depth_to_metres,
    image_from_cdr,
    image_to_rgb,
    odometry_to_camera_pose,
    rgb_to_image,
)
from msg_adapters.types import RclpyTypes, header, stamp_ns
from videopose_ros.backends.choice import BACKEND_CHOICES, PRECISION_CHOICES, choose_backend
from videopose_ros.data.shapes import class_extents
from videopose_ros.inference.early_encoder import EarlyEncoder
from videopose_ros.inference.engine import PoseEstimator
from videopose_ros.inference.frames import (
    DEFAULT_ROI_GROWTH,
    FUSION_MODES,
    DepthConfig,
    EngineConfig,
    EngineFrame,
    ObjectPose,
)
from videopose_ros.inference.motion import PoseBuffer
from videopose_ros.overlay import draw_overlay
from videopose_ros.owned_thread import start_owned_thread
from videopose_ros.spinning import spin_until_shutdown

THROTTLE_S = 5.0
MAX_UNPAIRED = 8  # images waiting for their camera_info / detections
UNPAIRED_WAIT_S = 0.5  # the longest an image waits (wall time) for its camera_info / detections
ODOM_WAIT_S = 0.05  # how long inference waits for odometry that lags the image
DEPTH_WAIT_S = 0.05  # and for a depth image that lags it
GIL_SWITCH_S = 0.0005
RESET_WAIT_S = 5.0  # the longest ~/reset waits for the step in progress to end


@dataclass
class PendingFrame:
    header: object
    frame: EngineFrame
    received: float  # time.monotonic() when the image arrived
    submitted: float  # time.monotonic() when it was converted and put in the slot


#: The node's stages, timed per frame and reported as medians on /diagnostics (``stage_<name>_ms``):
#: image arrival to its camera_info (and detections) paired; wait in the slot for the inference
#: thread (not counting the rest of this frame's own early dense stage); odometry lookup; engine
#: (its dense stage included, wherever it ran); the part of the engine that ran early, before the
#: frame was paired (so latency = hop + pairing + queued + odometry + engine - early + publishing);
#: publishing.
NODE_STAGES = ("pairing", "queued", "odometry", "engine", "early", "publish")
#: Parts of the engine stage reported on their own (``stage_engine_<name>_ms``): what depth and fusion cost.
ENGINE_PARTS = ("depth", "fusion")


def _extrinsic(values: list[float]) -> np.ndarray:
    """x y z qx qy qz qw (child frame <- optical frame) as 4 x 4."""
    from scipy.spatial.transform import Rotation

    out = np.eye(4)
    out[:3, :3] = Rotation.from_quat(values[3:]).as_matrix()
    out[:3, 3] = values[:3]
    return out


class PoseNode(Node):
    def __init__(self) -> None:
        super().__init__("pose_node")
        self._declare_parameters()
        p = self._params()
        self.types = RclpyTypes()
        choice = p["backend_choice"]
        self._slot: PendingFrame | None = None
        self._slot_lock = threading.Condition()
        self._stop = False
        self._reset_requested = False  # ~/reset: the inference thread clears the memory between steps
        # loaded on the inference thread that runs it (see videopose_ros.owned_thread); errors come here
        self.engine, self._worker = start_owned_thread(lambda: self._load_engine(p), self._work, "videopose-inference")
        image_from_cdr(serialize_message(Image()))  # builds rosbags' type store now, not on the first image (0.2 s)
        self.classes = self.engine.classes
        self.report = set(p["classes"]) if p["classes"] else set(self.classes)
        unknown = self.report - set(self.classes)
        if unknown:
            raise ValueError(f"parameter classes names unknown classes {sorted(unknown)}")
        self.extents = class_extents()
        self.odom_extrinsic = _extrinsic(p["odom_extrinsic"])
        self.poses = PoseBuffer(tolerance_s=p["sync_tolerance_s"])
        self.camera_infos: deque[tuple[int, object]] = deque(maxlen=30)
        self.detections: deque[tuple[int, list]] = deque(maxlen=30)
        self.depths: deque[tuple[int, np.ndarray]] = deque(maxlen=8)
        self.use_depth = p["use_depth"]
        self.sync_tolerance_ns = int(p["sync_tolerance_s"] * 1e9)
        self.use_detections = p["use_detections"]
        self.rectified = p["rectified"]
        # eager torch on the CPU keeps its thread pool per thread (videopose_ros.owned_thread): a
        # second thread running it would contend with the inference thread, so it encodes in the step
        early = p["encode_early"] and not (choice.backend == "torch" and p["device"] == "cpu")
        self._encoder = EarlyEncoder(self.engine.encode) if early else None

        qos = qos_profile_sensor_data if p["input_qos"] == "sensor_data" else QoSProfile(
            depth=10, reliability=ReliabilityPolicy.RELIABLE)
        # images come raw and are read by rosbags (msg_adapters.sensors.image_from_cdr): 1 ms less per image
        self.create_subscription(Image, "image", self._on_image, qos, raw=True)
        self.create_subscription(CameraInfo, "camera_info", self._on_camera_info, qos)
        self.create_subscription(Odometry, "odom", self._on_odom, qos)
        if self.use_detections:
            self.create_subscription(Detection2DArray, "detections", self._on_detections, qos)
        if self.use_depth:
            self.create_subscription(Image, "depth", self._on_depth, qos, raw=True)

        self.pub_detections = self.create_publisher(Detection3DArray, "~/detections", 10)
        self.pub_poses = self.create_publisher(PoseArray, "~/poses", 10)
        self.pub_markers = self.create_publisher(MarkerArray, "~/markers", 10)
        self.pub_overlay = self.create_publisher(Image, "~/overlay", 2)
        self.pub_tf = self.create_publisher(TFMessage, "/tf", 10) if p["publish_tf"] else None
        self.pub_diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                             reliability=ReliabilityPolicy.RELIABLE)
        self.pub_label_info = self.create_publisher(LabelInfo, "~/label_info", latched)
        self.pub_label_info.publish(label_info(self.types, self.types.new("std_msgs/msg/Header"), self.classes,
                                               p["min_score"]))
        self.pub_per_class = {}
        if p["per_class_topics"]:
            # without rclpy's default QoS-event handlers (two per publisher, which the executor walks
            # each time it waits): with 21 classes, 9.3 instead of 12.9 ms of executor time per frame
            quiet = PublisherEventCallbacks(use_default_callbacks=False)
            self.pub_per_class = {name: self.create_publisher(PoseStamped, f"~/pose_{name}", 10, event_callbacks=quiet)
                                  for name in self.classes if name in self.report}
        self.publish_overlay = p["publish_overlay"]
        self.create_service(Trigger, "~/reset", self._on_reset)

        self._last_warned: dict[str, float] = {}
        # stamp -> (image as rosbags reads it, its pixels, arrival time) waiting for its partners
        self._unpaired: OrderedDict[int, tuple[object, np.ndarray, float]] = OrderedDict()
        self._published_tracks: set[int] = set()
        self.stats = {"received": 0, "processed": 0, "skipped": 0, "rejected": 0, "without_odometry": 0}
        self.latencies: deque[float] = deque(maxlen=300)
        self.process_times: deque[float] = deque(maxlen=300)
        self.stage_times: dict[str, deque[float]] = {name: deque(maxlen=300) for name in NODE_STAGES}
        self.engine_stage_times: dict[str, deque[float]] = {name: deque(maxlen=300) for name in ENGINE_PARTS}
        self.create_timer(1.0, self._publish_diagnostics)
        self.get_logger().info(
            f"VideoPose on {p['device']} with {choice.backend} in {choice.precision} ({choice.reason}) "
            f"({'temporal' if self.engine.uses_memory else 'single-frame'} model, "
            f"{len(self.classes)} classes); ROIs from {'detections' if self.use_detections else 'the label head'}; "
            f"depth {'on' if self.use_depth else 'off'}; fusion {p['fusion']}")

    # --- parameters ------------------------------------------------------------------------

    def _declare_parameters(self) -> None:
        def number(name: str, value: float, lo: float, hi: float, text: str) -> None:
            self.declare_parameter(name, value, ParameterDescriptor(
                description=text, read_only=True,
                floating_point_range=[FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]))

        self.declare_parameter("checkpoint", "", ParameterDescriptor(
            description="model checkpoint; empty: the shipped temporal model", read_only=True))
        self.declare_parameter("device", "cpu", ParameterDescriptor(description="torch device: cpu or cuda",
                                                                    read_only=True))
        self.declare_parameter("backend", "auto", ParameterDescriptor(
            description=f"inference backend: {', '.join(BACKEND_CHOICES)} (auto: openvino on CPUs with bf16 "
            "hardware, else onnxruntime; the ONNX ones export on first use into the cache; checkpoint may then be "
            "an export folder)", read_only=True))
        self.declare_parameter("precision", "auto", ParameterDescriptor(
            description=f"numeric precision: {', '.join(PRECISION_CHOICES)} (auto: bfloat16 on openvino with bf16 "
            "hardware, else float32; bfloat16: torch or openvino; int8: the ONNX ones)", read_only=True))
        self.declare_parameter("threads", 0, ParameterDescriptor(
            description="inference threads; 0: the cores this process may use", read_only=True,
            integer_range=[IntegerRange(from_value=0, to_value=256, step=1)]))
        # 12: the label head proposes 5 to 15 ROIs a frame in 5-object scenes (false positives
        # among them), and a count first seen while streaming costs a 0.3 s compile beside the stream
        self.declare_parameter("warm_up_objects", 12, ParameterDescriptor(
            description="at start, run the model once per object count up to this on a blank frame (OpenVINO "
            "compiles a graph of about 45 MB per count), so that the first frames are not slow; 0: no warm-up",
            read_only=True,
            integer_range=[IntegerRange(from_value=0, to_value=32, step=1)]))
        self.declare_parameter("classes", [""], ParameterDescriptor(
            description="class names to report; empty: all", read_only=True))
        number("min_score", 0.0, 0.0, 1.0, "objects scoring less are not reported")
        number("sync_tolerance_s", 0.01, 0.0, 1.0, "largest stamp difference paired as one frame (s)")
        number("max_gap_s", 1.0, 0.0, 60.0, "a longer gap between frames resets the memory (s)")
        number("roi_growth", DEFAULT_ROI_GROWTH, 0.0, 1.0, "share of each box's width and height added before the "
               "network (trained on loose boxes); the published boxes stay as found")
        self.declare_parameter("odom_extrinsic", [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], ParameterDescriptor(
            description="static transform child frame of odom <- camera optical frame: x y z qx qy qz qw",
            read_only=True))
        self.declare_parameter("input_qos", "sensor_data", ParameterDescriptor(
            description="QoS of the inputs: sensor_data (best effort) or reliable", read_only=True))
        self.declare_parameter("rectified", False, ParameterDescriptor(
            description="images are rectified: take the intrinsics from camera_info P instead of K", read_only=True))
        self.declare_parameter("use_detections", False, ParameterDescriptor(
            description="take ROIs from the detections topic instead of the label head", read_only=True))
        self.declare_parameter("encode_early", True, ParameterDescriptor(
            description="start an image's dense stage as soon as it arrives, on a thread of its own: before its "
            "camera_info and detections are paired with it, beside the previous frame's per-object stage "
            "(not with eager torch on the CPU)", read_only=True))
        self.declare_parameter("use_depth", False, ParameterDescriptor(
            description="measure each translation in the depth topic (registered to the image: same size and "
            "stamp, 16UC1 mm or 32FC1 m) and refine the pose by ICP; a frame without usable depth keeps the RGB "
            "estimate", read_only=True))
        number("icp_max_ms", 8.0, 0.0, 1000.0, "use_depth: how long ICP may refine each object (ms; a frame's "
               "objects are refined together, for this times their number); 0: no bound")
        self.declare_parameter("fusion", "static", ParameterDescriptor(
            description="static: fuse each object's estimates in the world frame with the odometry (objects that "
            "stand still; a moved one restarts its track); none: each frame on its own. Without odometry nothing "
            "is fused", read_only=True))
        self.declare_parameter("per_class_topics", True, ParameterDescriptor(
            description="publish ~/pose_<class> for each class", read_only=True))
        self.declare_parameter("publish_tf", True, ParameterDescriptor(description="publish /tf", read_only=True))
        self.declare_parameter("publish_overlay", True, ParameterDescriptor(
            description="draw ~/overlay while someone subscribes", read_only=True))

    def _params(self) -> dict:
        p = {name: self.get_parameter(name).value for name in (
            "checkpoint", "device", "backend", "precision", "threads", "warm_up_objects", "classes", "min_score",
            "sync_tolerance_s", "max_gap_s", "roi_growth", "odom_extrinsic", "input_qos", "rectified", "use_detections",
            "encode_early", "use_depth", "icp_max_ms", "fusion", "per_class_topics", "publish_tf", "publish_overlay")}
        p["classes"] = [c for c in p["classes"] if c]
        try:  # auto resolved here, where a bad name is refused
            p["backend_choice"] = choose_backend(p["backend"], p["precision"], p["device"])
        except ValueError as exc:
            raise ValueError(f"parameter {exc}") from exc
        if p["fusion"] not in FUSION_MODES:
            raise ValueError(f"parameter fusion must be one of {', '.join(FUSION_MODES)}, got {p['fusion']!r}")
        if p["input_qos"] not in ("sensor_data", "reliable"):
            raise ValueError(f"parameter input_qos must be sensor_data or reliable, got {p['input_qos']!r}")
        extrinsic = list(p["odom_extrinsic"])
        if len(extrinsic) != 7 or not np.all(np.isfinite(extrinsic)) or np.linalg.norm(extrinsic[3:]) < 1e-6:
            raise ValueError(f"parameter odom_extrinsic must be x y z qx qy qz qw, got {extrinsic}")
        return p

    # --- inputs -----------------------------------------------------------------------------

    def _warn(self, kind: str, text: str) -> None:
        """A warning at most every THROTTLE_S seconds per kind of problem (rclpy's own throttle
        is per call site, which would let one problem hide another)."""
        now = time.monotonic()
        if now - self._last_warned.get(kind, -np.inf) >= THROTTLE_S:
            self._last_warned[kind] = now
            self.get_logger().warning(text)

    def _on_camera_info(self, msg: CameraInfo) -> None:
        try:
            self.camera_infos.append((stamp_ns(msg.header), camera_info_to_model(msg, self.rectified)))
        except MessageError as exc:
            self._warn("camera_info", f"camera_info rejected: {exc}")
            return
        self._try_pairing()

    def _on_odom(self, msg: Odometry) -> None:
        try:
            self.poses.add(stamp_ns(msg.header) / 1e9, odometry_to_camera_pose(msg, self.odom_extrinsic))
        except (MessageError, ValueError) as exc:
            self._warn("odometry", f"odometry rejected: {exc}")

    def _on_depth(self, raw: bytes) -> None:
        try:
            msg = image_from_cdr(raw)
            self.depths.append((stamp_ns(msg.header), depth_to_metres(msg)))
        except MessageError as exc:
            self._warn(f"depth: {str(exc)[:40]}", f"depth image rejected: {exc}")

    def _depth_at(self, stamp: float) -> np.ndarray | None:
        """The depth image with this stamp (within sync_tolerance_s); one lagging the colour image
        is waited for briefly. None: the frame keeps the RGB estimate, with a throttled warning."""
        stamp_ns_ = round(stamp * 1e9)
        deadline = time.monotonic() + DEPTH_WAIT_S
        while True:
            found = self._match(self.depths, stamp_ns_) if self.depths else None
            newest = self.depths[-1][0] if self.depths else -1
            if found is not None or time.monotonic() > deadline or newest >= stamp_ns_:
                break
            time.sleep(0.002)
        if found is None:
            self._warn("no depth", f"no depth image within {self.sync_tolerance_ns / 1e6:.0f} ms of the image at "
                       f"{stamp:.3f} s: its objects keep the RGB estimate")
        return found

    def _on_detections(self, msg: Detection2DArray) -> None:
        try:
            self.detections.append((stamp_ns(msg.header), detection2d_array_to_boxes(msg)))
        except MessageError as exc:
            self._warn("detections", f"detections rejected: {exc}")
            return
        self._try_pairing()

    def _match(self, buffer: deque, stamp: int) -> object | None:
        best = min(buffer, key=lambda item: abs(item[0] - stamp), default=None)
        if best is None or abs(best[0] - stamp) > self.sync_tolerance_ns:
            return None
        return best[1]

    def _on_image(self, raw: bytes) -> None:
        """Hold the image until its camera_info (and detections, when used) with the same stamp
        are there, since topics arrive in any order. When an image comes, those that have waited
        longer than UNPAIRED_WAIT_S, and the oldest of too many waiting, are given up. The wait is
        timed by the clock, not by stamps, so that the last frame before a bag loop still pairs
        when the loop's first image comes before that frame's partners."""
        self.stats["received"] += 1
        try:
            msg = image_from_cdr(raw)
        except MessageError as exc:
            self.stats["rejected"] += 1
            self._warn("image bytes", f"image rejected: {exc}")
            return
        received = time.monotonic()
        newest = stamp_ns(msg.header)
        try:
            rgb = image_to_rgb(msg)
        except MessageError as exc:
            self.stats["rejected"] += 1
            self._warn(f"image: {str(exc)[:40]}", f"image at {newest / 1e9:.3f} s skipped: {exc}")
            return
        if newest in self._unpaired:  # the same stamp again (a very short bag looped): the older one is given up
            del self._unpaired[newest]
            self.stats["rejected"] += 1
            self._warn("same stamp", f"image at {newest / 1e9:.3f} s skipped: a newer image has the same stamp")
        self._unpaired[newest] = (msg, rgb, received)
        if self._encoder is not None:
            self._encoder.offer(rgb)
        stale = [s for s, (_, _, at) in self._unpaired.items() if received - at > UNPAIRED_WAIT_S]
        while len(self._unpaired) - len(stale) > MAX_UNPAIRED:
            stale.append(next(s for s in self._unpaired if s not in stale))
        for old in stale:  # waited too long, or too many waiting: given up
            del self._unpaired[old]
            self.stats["rejected"] += 1
            missing = "camera_info" if self._match(self.camera_infos, old) is None else "detections"
            self._warn(f"unpaired {missing}", f"image at {old / 1e9:.3f} s skipped: no {missing} with its stamp")
        self._try_pairing()

    def _try_pairing(self) -> None:
        for stamp in list(self._unpaired):
            camera = self._match(self.camera_infos, stamp)
            boxes = self._match(self.detections, stamp) if self.use_detections else None
            if camera is not None and (boxes is not None or not self.use_detections):
                self._submit(*self._unpaired.pop(stamp), camera, boxes)

    def _submit(self, msg: object, rgb: np.ndarray, received: float, camera: object, boxes: list | None) -> None:
        stamp = stamp_ns(msg.header)
        try:
            check_image_matches(rgb.shape[1], rgb.shape[0], camera)
        except MessageError as exc:
            self.stats["rejected"] += 1
            self._warn(f"image: {str(exc)[:40]}", f"image at {stamp / 1e9:.3f} s skipped: {exc}")
            return
        frame = EngineFrame(rgb, camera.K, stamp / 1e9, None, boxes)  # the camera pose is looked up in the worker
        output_header = header(self.types, stamp, str(msg.header.frame_id))  # rclpy's, for the outputs
        with self._slot_lock:
            if self._slot is not None:
                self.stats["skipped"] += 1
            self._slot = PendingFrame(output_header, frame, received, time.monotonic())
            self._slot_lock.notify()

    # --- inference and outputs ----------------------------------------------------------------

    @staticmethod
    def _load_engine(p: dict) -> PoseEstimator:
        choice = p["backend_choice"]
        engine = PoseEstimator.from_checkpoint(p["checkpoint"] or None, device=p["device"],
                                               config=EngineConfig(min_score=p["min_score"], max_gap_s=p["max_gap_s"],
                                                                   roi_growth=p["roi_growth"],
                                                                   use_depth=p["use_depth"], fusion=p["fusion"],
                                                                   depth=DepthConfig(max_ms=p["icp_max_ms"] or None)),
                                               backend=choice.backend, precision=choice.precision,
                                               threads=p["threads"] or None)
        engine.warm_up(p["warm_up_objects"])
        return engine

    def _work(self) -> None:
        """The inference loop; frames come only once __init__ is done and ``self.engine`` is set."""
        while True:
            with self._slot_lock:
                while self._slot is None and not self._reset_requested and not self._stop:
                    self._slot_lock.wait(timeout=0.5)
                if self._stop:
                    return
                if self._reset_requested:
                    self.engine.reset()
                    self._reset_requested = False
                    self._slot_lock.notify_all()  # the waiting ~/reset call
                    if self._slot is None:
                        continue
                pending, self._slot = self._slot, None
            self._process(pending)

    def _process(self, pending: PendingFrame) -> None:
        # its dense stage, if the encoder ran it (waited for here, while queued, if it runs now)
        early = self._encoder.take(pending.frame.rgb) if self._encoder is not None else None
        try:
            start = time.monotonic()
            pending.frame.camera_pose = self._camera_pose(pending.frame.stamp)
            if self.use_depth:
                pending.frame.depth = self._depth_at(pending.frame.stamp)
            looked_up = time.monotonic()
            poses = self.engine.step(pending.frame, early.encoded if early else None)
            inferred = time.monotonic()
            self._publish(pending, [p for p in poses if p.class_name in self.report])
            done = time.monotonic()
            waited_from = max(pending.submitted, early.ended) if early else pending.submitted
            ran_early = max(0.0, min(early.ended, pending.submitted) - early.started) if early else 0.0
            engine = inferred - looked_up + (early.ended - early.started if early else 0.0)
            for name, seconds in zip(NODE_STAGES, (pending.submitted - pending.received, max(0.0, start - waited_from),
                                                   looked_up - start, engine, ran_early, done - inferred),
                                     strict=True):
                self.stage_times[name].append(seconds)
            for name in ENGINE_PARTS:
                self.engine_stage_times[name].append(self.engine.timings.get(name, 0.0))
            self.process_times.append(done - start)
            self.latencies.append(done - pending.received)
            self.stats["processed"] += 1
            if pending.frame.camera_pose is None:
                self.stats["without_odometry"] += 1
                self._warn("no odometry", "no odometry at the image stamp: the memory moves with identity motion")
            for note in self.engine.depth_notes:
                self._warn(f"depth: {note.split(':')[0]}", f"depth stage at {pending.frame.stamp:.3f} s: {note}; "
                           "the RGB estimate is kept")
            for name, count in self.engine.stats.unknown_classes.items():
                self._warn(f"unknown {name}", f"detections name an unknown class {name!r} ({count} so far)")
        except Exception as exc:
            self.stats["rejected"] += 1
            self._warn("failed", f"frame at {pending.frame.stamp:.3f} s failed: {exc.__class__.__name__}: {exc}")

    def _camera_pose(self, stamp: float) -> np.ndarray | None:
        """The camera pose at ``stamp``; odometry a little behind the image is waited for briefly."""
        deadline = time.monotonic() + ODOM_WAIT_S
        while True:
            pose = self.poses.at(stamp)
            if pose is not None or time.monotonic() > deadline or self.poses.newest() >= stamp:
                return pose
            time.sleep(0.002)

    def _publish(self, pending: PendingFrame, poses: list[ObjectPose]) -> None:
        """The outputs of a frame. ``~/detections`` and ``~/poses`` always; the others are built
        only while someone subscribes (building them costs about 2.6 ms of Python per frame)."""
        header = pending.header
        types = self.types
        self.pub_detections.publish(poses_to_detection3d_array(types, header, poses, self.extents))
        self.pub_poses.publish(poses_to_pose_array(types, header, poses))
        for pose in poses:
            publisher = self.pub_per_class.get(pose.class_name)
            if publisher is not None and publisher.get_subscription_count() > 0:
                publisher.publish(pose_to_pose_stamped(types, header, pose))
        if self.pub_tf is not None and poses and self.pub_tf.get_subscription_count() > 0:
            self.pub_tf.publish(poses_to_tf_message(types, header, poses))
        if self.pub_markers.get_subscription_count() > 0:
            # markers of tracks that ended are deleted; while no one listens, none are sent or ended
            tracks = {p.track_id for p in poses}
            self.pub_markers.publish(poses_to_marker_array(types, header, poses, self.extents,
                                                           sorted(self._published_tracks - tracks)))
            self._published_tracks = tracks
        if self.publish_overlay and self.pub_overlay.get_subscription_count() > 0:
            picture = draw_overlay(pending.frame.rgb, pending.frame.K, poses, self.extents)
            self.pub_overlay.publish(rgb_to_image(types, picture, header))

    def _on_reset(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """Clear the memory on the inference thread, between two steps (never during one), and
        answer once it is done."""
        with self._slot_lock:
            self._reset_requested = True
            self._slot_lock.notify_all()
            response.success = self._slot_lock.wait_for(lambda: not self._reset_requested, timeout=RESET_WAIT_S)
        if response.success:
            response.message = "memory cleared"
            self.get_logger().info("memory reset on request")
        else:
            response.message = (f"inference busy for over {RESET_WAIT_S:.0f} s: "
                                "the memory is cleared before the next frame")
            self.get_logger().warning(response.message)
        return response

    def _publish_diagnostics(self) -> None:
        status = DiagnosticStatus(name=f"{self.get_fully_qualified_name()}: VideoPose", hardware_id="videopose")
        # copies first: the inference thread appends to these deques while this timer reads them,
        # and iterating a deque that changes raises (list() and sorted() copy it in one step)
        process_times = list(self.process_times)
        stage_times = {name: list(times) for name, times in self.stage_times.items()}
        rate = 1.0 / statistics.mean(process_times) if process_times else 0.0
        latency = sorted(self.latencies)
        values = {
            **{k: str(v) for k, v in self.stats.items()},
            "inference_rate_hz": f"{rate:.2f}",
            "latency_median_ms": f"{1000 * latency[len(latency) // 2]:.1f}" if latency else "n/a",
            "latency_p95_ms": f"{1000 * latency[int(0.95 * (len(latency) - 1))]:.1f}" if latency else "n/a",
            "warp_uses_odometry": str(len(self.poses) > 0 and self.stats["without_odometry"] < self.stats["processed"]),
            "memory_resets": str(sum(self.engine.stats.resets.values())),
            "depth_measured": str(self.engine.stats.depth_measured),
            "depth_fallbacks": str(sum(self.engine.stats.depth_fallbacks.values())),
            "fusion_outliers": str(self.engine.stats.fusion_outliers),
            "fusion_restarts": str(self.engine.stats.fusion_restarts),
            **{f"stage_engine_{name}_ms": f"{1000 * statistics.median(times):.2f}" if times else "n/a"
               for name, times in ((n, list(t)) for n, t in self.engine_stage_times.items())},
            **{f"stage_{name}_ms": f"{1000 * statistics.median(times):.2f}" if times else "n/a"
               for name, times in stage_times.items()},
        }
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        status.level = DiagnosticStatus.OK if self.stats["processed"] else DiagnosticStatus.WARN
        status.message = "running" if self.stats["processed"] else "waiting for frames"
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.pub_diagnostics.publish(array)

    def destroy_node(self) -> None:
        with self._slot_lock:
            self._stop = True
            self._slot_lock.notify()
        self._worker.join(timeout=5.0)
        if self._encoder is not None:
            self._encoder.stop()
        super().destroy_node()


def main(argv: list[str] | None = None) -> None:
    # The executor thread and the inference thread take turns at the GIL; with Python's default
    # 5 ms switch interval, every hand-over can stall the other thread that long.
    sys.setswitchinterval(GIL_SWITCH_S)
    rclpy.init(args=argv)
    node = None
    try:
        node = PoseNode()
        spin_until_shutdown(node)
    except (KeyboardInterrupt, ExternalShutdownException):  # while the node starts
        pass
    except (ValueError, OSError) as exc:  # bad parameters, checkpoint, export or cache folder
        print(f"pose_node: error: {exc}", file=sys.stderr)
        sys.exit(2)
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


if __name__ == "__main__":
    main()
