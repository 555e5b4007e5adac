"""Streaming inference: one frame in, the poses of its objects out, memory kept per object.

``PoseEstimator`` is the one inference path of the project: ``videopose eval``, bag replay and
the ROS node all feed it frames. A frame is an RGB image at any size with its intrinsics, the
camera pose (world->camera, or None when no odometry is known), a stamp and, optionally, boxes
from an external detector. The engine resizes the image to the model's input (rescaling K and the
boxes), takes the ROIs from those boxes or from the label head's proposals, continues each
object's track and memory, and returns object poses in the camera frame with boxes in the
input image's pixels.

Two optional stages follow the network (``EngineConfig``): the depth stage (``use_depth``) measures
each object's translation in the frame's registered depth image and refines the pose by ICP
(``inference.depth``); fusion (``fusion: static``, with odometry) fuses each track in the world
frame (``inference.fusion``). Every pose carries its 6 x 6 covariance from ``UncertaintyModel``,
fused or not.

Memory resets when the stamp goes backwards, when the time since the last frame exceeds
``max_gap_s``, on ``reset()``, and per track after ``max_absent`` frames without it.
"""

from __future__ import annotations

import logging
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import torch

from videopose_ros.backends import InferenceBackend, TorchBackend, open_backend
from videopose_ros.geometry import grow_boxes, matrix_to_quat, quat_to_matrix, scale_intrinsics, scale_pixels
from videopose_ros.inference.depth import DepthTask, ObjectModel, refine_objects, spread_rotations
from videopose_ros.inference.frames import EngineConfig, EngineFrame, ExternalBox, ObjectPose
from videopose_ros.inference.fusion import TrackFusion, pose_covariance, ray_covariance
from videopose_ros.inference.proposals import label_map, label_proposals
from videopose_ros.inference.tracks import TrackMemory
from videopose_ros.model import Rois, VideoPose
from videopose_ros.model.videopose import FrameMaps

LOG = logging.getLogger(__name__)


@dataclass
class EngineStats:
    frames: int = 0
    resets: dict[str, int] = field(default_factory=Counter)
    unknown_classes: dict[str, int] = field(default_factory=Counter)
    without_odometry: int = 0
    depth_measured: int = 0  # objects whose translation came from the depth image
    depth_fallbacks: dict[str, int] = field(default_factory=Counter)  # objects that kept the RGB estimate, by why
    fusion_outliers: int = 0  # estimates gated out of their track
    fusion_restarts: int = 0  # tracks restarted after outliers in a row (a moved object)


#: The engine's stages, as ``PoseEstimator.timings`` names them.
STAGES = ("prepare", "dense", "proposals", "objects", "depth", "fusion", "outputs")


@dataclass(frozen=True)
class EncodedImage:
    """The dense stage of one image, run ahead of the rest of its frame (``PoseEstimator.encode``):
    it needs only the pixels, so a caller may run it while the frame's intrinsics, camera pose and
    boxes are still on their way. It keeps no memory state."""

    rgb: np.ndarray  # the image it was computed from (``step`` checks that its frame holds the same)
    maps: FrameMaps
    sx: float  # model input / image, horizontally and vertically
    sy: float
    seconds: dict[str, float]  # its "prepare" and "dense" stage times


class PoseEstimator:
    def __init__(self, model: VideoPose | InferenceBackend, classes: list[str], config: EngineConfig = EngineConfig(),
                 device: str = "cpu", model_points: dict[str, np.ndarray] | None = None) -> None:
        """``model``: a network (run eagerly, on a copy, so that the caller's model, e.g. one being
        trained, is untouched) or a backend from ``videopose_ros.backends``. ``model_points``: each
        class's model points (M x 3, metres) for the depth stage's ICP (default: the built-in
        shapes, which the synthetic data is made of)."""
        self.backend = TorchBackend(model, device) if isinstance(model, VideoPose) else model
        self.classes = list(classes)
        self.config = config
        self.device = torch.device(device)
        self.memory = TrackMemory(config.min_iou, config.max_absent)
        cfg = self.backend.config
        self.memory_shape = (cfg.memory_channels, cfg.roi_size, cfg.roi_size) if self.backend.has_memory else None
        #: seconds of each stage (``STAGES``) of the last ``step``
        self.timings: dict[str, float] = {}
        self._ids = {name: i + 1 for i, name in enumerate(self.classes)}
        self._last_stamp: float | None = None
        self._warned_no_odometry = False
        self.stats = EngineStats()
        self._last_logits: torch.Tensor | None = None
        self._last_labels: np.ndarray | None = None
        self.fusion = TrackFusion(config.fusion_settings)
        self._model_points = model_points
        self._object_models: dict[str, ObjectModel] = {}
        #: why objects of the last frame kept their RGB estimate in the depth stage (for the node's log)
        self.depth_notes: list[str] = []
        #: per track, its last depth-refined rotation (camera frame) and that frame's camera pose
        self._refined: dict[int, tuple[np.ndarray, np.ndarray | None]] = {}
        self._spread = spread_rotations(config.depth.restarts)
        self._depth_frames: Counter[int] = Counter()  # frames each track has been refined in (the restarts' turn)

    @classmethod
    def from_checkpoint(cls, path: str | Path | None = None, device: str = "cpu",
                        config: EngineConfig = EngineConfig(), backend: str = "torch",
                        precision: str = "float32", threads: int | None = None,
                        model_points: dict[str, np.ndarray] | None = None) -> PoseEstimator:
        """The engine around a checkpoint (None: the shipped temporal model) or an export folder,
        on ``backend`` (torch, onnxruntime, openvino) in ``precision`` with ``threads`` (None: the
        cores this process may use)."""
        runner, classes = open_backend(path, backend, device, precision, threads)
        return cls(runner, classes, config, device, model_points)

    @property
    def last_labels(self) -> np.ndarray | None:
        """The predicted segmentation of the last frame at the model input size (computed when
        first asked for: a frame with external boxes does not need it)."""
        if self._last_labels is None and self._last_logits is not None:
            self._last_labels = label_map(self._last_logits)
        return self._last_labels

    @property
    def uses_memory(self) -> bool:
        return self.memory_shape is not None

    def reset(self, reason: str = "requested") -> None:
        """Forget every object's memory and fused state (tracks restart)."""
        self.memory.reset()
        self.fusion.reset()
        self._last_stamp = None
        self.stats.resets[reason] += 1

    def warm_up(self, max_objects: int = 5) -> None:
        """One step per ROI count from 1 to ``max_objects`` on a blank frame, then forget them
        (memory, stamps, stats): a runtime's first runs allocate, and OpenVINO compiles a graph
        per ROI count, which would otherwise slow a live stream's first frames (measured on
        OpenVINO: 0.4 s for the first frame, and 19 of the first 25 frames at 30 Hz skipped).
        With depth, every class's nearest-point table is built here too (about 60 ms each)."""
        if self.config.use_depth:
            for name in self.classes:
                self._object_model(name)
        cfg = self.backend.config
        h, w = cfg.input_height, cfg.input_width
        blank = np.zeros((h, w, 3), dtype=np.uint8)
        K = np.array([[float(w), 0.0, w / 2], [0.0, float(w), h / 2], [0.0, 0.0, 1.0]])
        side = min(h, w) / 4
        frames = [EngineFrame(blank, K, 0.0, np.eye(4), [
            ExternalBox(self.classes[i % len(self.classes)], np.array([2.0 * i, 0.0, 2.0 * i + side, side]))
            for i in range(count)]) for count in range(1, max_objects + 1)]
        for frame in frames:
            self.step(frame)
        self.backend.wait_until_compiled()
        for frame in frames:  # the first run of each compiled graph allocates too
            self.step(frame)
        self.memory.reset()
        self.fusion.reset()
        self._refined.clear()
        self._depth_frames.clear()
        self._last_stamp, self._last_logits, self._last_labels = None, None, None
        self.stats = EngineStats()

    def _check_time(self, stamp: float) -> None:
        last = self._last_stamp
        if last is not None and stamp < last:
            LOG.info("stamp went back from %.3f to %.3f s: memory reset", last, stamp)
            self.reset("stamp backwards")
        elif last is not None and stamp - last > self.config.max_gap_s:
            LOG.info("%.3f s since the last frame (limit %.3f): memory reset", stamp - last, self.config.max_gap_s)
            self.reset("time gap")
        self._last_stamp = stamp

    def _prepare(self, rgb: np.ndarray) -> tuple[torch.Tensor, float, float]:
        """The image as the model's normalised input tensor, and the scale factors to it."""
        rgb = np.asarray(rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ValueError(f"image must be H x W x 3 uint8 RGB, got {rgb.dtype} {rgb.shape}")
        h, w = rgb.shape[:2]
        cfg = self.backend.config
        width, height = cfg.input_width, cfg.input_height
        sx, sy = width / w, height / h
        if (w, h) != (width, height):
            rgb = cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA if width < w else cv2.INTER_LINEAR)
        # in numpy, so that no torch thread pool runs here (``encode`` may run on a thread of its
        # own); channels-last strides, as the backends take it
        pixels = np.divide(np.ascontiguousarray(rgb).transpose(2, 0, 1)[None], np.float32(255.0), dtype=np.float32)
        return torch.from_numpy(pixels).to(self.device), sx, sy

    @torch.inference_mode()
    def encode(self, rgb: np.ndarray) -> EncodedImage:
        """The dense stage of ``rgb`` (resize, normalisation, backbone and decoders), for a later
        ``step(frame, encoded)`` of the frame that holds this image."""
        clock = _StageClock({})
        image, sx, sy = self._prepare(rgb)
        clock.lap("prepare")
        maps = self.backend.encode(image)
        clock.lap("dense")
        return EncodedImage(rgb, maps, sx, sy, {name: clock.into[name] for name in ("prepare", "dense")})

    def _rois(self, frame: EngineFrame, label_logits: torch.Tensor, sx: float, sy: float
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(class ids, boxes on the model input, scores) of this frame's ROIs."""
        cfg = self.config
        if frame.boxes is None:
            found = label_proposals(label_logits, cfg.min_area, cfg.max_per_class, self.last_labels)
            rows = [(p.class_id, p.box, p.score) for p in found if p.score >= cfg.min_score]
        else:
            rows = []
            for det in frame.boxes:
                class_id = self._ids.get(det.class_name)
                if class_id is None:
                    self.stats.unknown_classes[det.class_name] += 1
                    continue
                box = np.asarray(det.box, dtype=np.float64).reshape(4)
                if det.score < cfg.min_score or not np.all(np.isfinite(box)) or box[2] <= box[0] or box[3] <= box[1]:
                    continue
                rows.append((class_id, scale_pixels(box, sx, sy), float(det.score)))
        if not rows:
            return np.zeros(0, dtype=np.int64), np.zeros((0, 4)), np.zeros(0)
        return (np.array([r[0] for r in rows], dtype=np.int64), np.stack([r[1] for r in rows]),
                np.array([r[2] for r in rows]))

    @torch.inference_mode()
    def step(self, frame: EngineFrame, encoded: EncodedImage | None = None) -> list[ObjectPose]:
        """The poses of this frame's objects, best score first; ``encoded``: its image's dense
        stage when already run by ``encode`` (the result is the same)."""
        if encoded is not None and encoded.rgb is not frame.rgb:
            raise ValueError("encoded image belongs to another frame")
        if encoded is None:
            encoded = self.encode(frame.rgb)
        clock = _StageClock(self.timings)
        self.timings.update(encoded.seconds)
        maps, sx, sy = encoded.maps, encoded.sx, encoded.sy
        K = torch.as_tensor(scale_intrinsics(np.asarray(frame.K, dtype=np.float64), sx, sy),
                            dtype=torch.float32, device=self.device)[None]
        self._check_time(float(frame.stamp))
        self.stats.frames += 1
        if frame.camera_pose is None:
            self.stats.without_odometry += 1
            if not self._warned_no_odometry:
                LOG.warning("no camera pose: the memory is carried with identity motion")
                self._warned_no_odometry = True
            camera_pose = torch.eye(4, device=self.device)[None]
        else:
            camera_pose = torch.as_tensor(np.asarray(frame.camera_pose), dtype=torch.float32,
                                          device=self.device).reshape(1, 4, 4)
        clock.lap("prepare")
        self._last_logits, self._last_labels = maps.label_logits[0], None
        class_ids, boxes, scores = self._rois(frame, maps.label_logits[0], sx, sy)
        clock.lap("proposals")
        if len(class_ids) == 0:
            self.memory.age()
            clock.lap("outputs")
            return []
        # the network (and the tracks, whose boxes its state carries) sees the ROIs as loose as in
        # training; the outputs and the depth stage keep the detector's boxes
        roi_boxes = grow_boxes(boxes, self.config.roi_growth)
        box_t = torch.as_tensor(roi_boxes, dtype=torch.float32, device=self.device)
        rois = Rois(box_t, torch.zeros(len(class_ids), dtype=torch.long, device=self.device),
                    torch.as_tensor(class_ids, device=self.device))
        track_ids = self.memory.associate(class_ids, roi_boxes, scores)
        state = self.memory.state(track_ids, box_t, camera_pose[0], self.memory_shape)
        pose, new_state = self.backend.objects(maps, rois, K, camera_pose, state)
        clock.lap("objects")
        self.memory.update(track_ids, class_ids, new_state)
        rotations = quat_to_matrix(pose.quaternion.double()).cpu().numpy()
        translations = pose.translation.double().cpu().numpy()
        image_boxes = scale_pixels(boxes, 1.0 / sx, 1.0 / sy)
        K_image = np.asarray(frame.K, dtype=np.float64)
        measured = np.zeros(len(class_ids), dtype=bool)
        self.depth_notes = []
        fusing = self.config.fusion == "static" and frame.camera_pose is not None
        if self.config.use_depth and frame.depth is not None:
            measured = self._depth_stage(frame, class_ids, image_boxes, rotations, translations,
                                         [self._icp_starts(int(t), frame.camera_pose) for t in track_ids])
            for i, track_id in enumerate(track_ids):
                if measured[i]:
                    self._refined[int(track_id)] = (rotations[i].copy(), frame.camera_pose)
        for track_id in set(self._refined) - set(self.memory.tracks):
            del self._refined[track_id]
            self._depth_frames.pop(track_id, None)
        clock.lap("depth")
        covariances = [self._covariance(translations[i], K_image, bool(measured[i])) for i in range(len(class_ids))]
        if fusing:
            world_to_camera = np.asarray(frame.camera_pose, dtype=np.float64).reshape(4, 4)
            for i, track_id in enumerate(track_ids):
                estimate = np.eye(4)
                estimate[:3, :3], estimate[:3, 3] = rotations[i], translations[i]
                outcome = self.fusion.update(int(track_id), estimate, covariances[i], world_to_camera,
                                             refined=bool(measured[i]))
                rotations[i], translations[i] = outcome.pose[:3, :3], outcome.pose[:3, 3]
                covariances[i] = outcome.covariance
                self.stats.fusion_outliers += int(outcome.outlier)
                self.stats.fusion_restarts += int(outcome.restarted)
            self.fusion.keep(set(self.memory.tracks))
        clock.lap("fusion")
        quaternions = matrix_to_quat(rotations)  # w >= 0, consistent with the matrices
        out = [
            ObjectPose(int(c), self.classes[int(c) - 1], int(t), rotations[i], quaternions[i],
                       translations[i], image_boxes[i], float(scores[i]), covariances[i])
            for i, (c, t) in enumerate(zip(class_ids, track_ids, strict=True))
        ]
        clock.lap("outputs")
        return sorted(out, key=lambda p: -p.score)

    def _icp_starts(self, track_id: int, camera_pose: np.ndarray | None) -> list[np.ndarray]:
        """Rotations ICP starts from besides the network's: for a new track every spread rotation;
        then the track's last refined rotation carried into this camera (by the camera motion when
        both poses are known, else as it was: consecutive frames differ little) and the next
        ``restarts_per_frame`` spread rotations in turn, so that a wrong fit is left again."""
        if track_id not in self._refined:
            return list(self._spread)
        rotation, then = self._refined[track_id]
        if then is not None and camera_pose is not None:
            rotation = np.asarray(camera_pose)[:3, :3] @ np.asarray(then)[:3, :3].T @ rotation
        turn = self._depth_frames[track_id]
        self._depth_frames[track_id] += 1
        count = min(self.config.depth.restarts_per_frame, len(self._spread))
        chosen = [self._spread[(turn * count + k) % len(self._spread)] for k in range(count)] if self._spread else []
        return [rotation, *chosen]

    def _object_model(self, name: str) -> ObjectModel:
        if name not in self._object_models:
            if self._model_points is not None and name in self._model_points:
                points = self._model_points[name]
            else:
                from videopose_ros.data.shapes import CLASS_SHAPES

                if name not in CLASS_SHAPES:
                    raise ValueError(f"no model points for class {name!r} (give model_points for the depth stage)")
                points = CLASS_SHAPES[name].sample_surface(1000, np.random.default_rng(0))
            self._object_models[name] = ObjectModel.from_points(points)
        return self._object_models[name]

    def _depth_stage(self, frame: EngineFrame, class_ids: np.ndarray, image_boxes: np.ndarray,
                     rotations: np.ndarray, translations: np.ndarray,
                     starts: list[list[np.ndarray]]) -> np.ndarray:
        """Refine ``rotations`` and ``translations`` in place with the frame's depth image; which
        objects were measured. A depth image that does not fit the frame is skipped whole."""
        depth = np.asarray(frame.depth)
        measured = np.zeros(len(class_ids), dtype=bool)
        if depth.shape != frame.rgb.shape[:2]:
            self._depth_fallback(f"depth image of shape {depth.shape}, colour {frame.rgb.shape[1]}x"
                                 f"{frame.rgb.shape[0]}: not registered to it", len(class_ids), "depth size")
            return measured
        labels = self.last_labels if self.config.depth.label_mask else None
        height, width = depth.shape
        names = [self.classes[int(class_id) - 1] for class_id in class_ids]
        tasks = []
        for i, (class_id, name) in enumerate(zip(class_ids, names, strict=True)):
            mask = None
            if labels is not None:
                mask = cv2.resize((labels == class_id).astype(np.uint8), (width, height),
                                  interpolation=cv2.INTER_NEAREST).astype(bool)
            tasks.append(DepthTask(rotations[i], translations[i], image_boxes[i], self._object_model(name), mask,
                                   starts[i]))
        results = refine_objects(tasks, depth, frame.K, self.config.depth)
        for i, (name, result) in enumerate(zip(names, results, strict=True)):
            if result.measured:
                rotations[i], translations[i] = result.rotation, result.translation
                measured[i] = True
                self.stats.depth_measured += 1
            else:
                self._depth_fallback(f"{name}: {result.reason} ({result.pixels} valid in its box, "
                                     f"{self.config.depth.min_pixels} wanted)", 1, result.reason)
        return measured

    def _depth_fallback(self, note: str, count: int, key: str | None = None) -> None:
        self.depth_notes.append(note)
        self.stats.depth_fallbacks[key or note] += count

    def _covariance(self, translation: np.ndarray, K: np.ndarray, measured: bool) -> np.ndarray:
        """The 6 x 6 covariance of one frame's estimate (``UncertaintyModel``)."""
        u = self.config.uncertainty
        if measured:
            along, lateral, rotation = u.depth_along_m, u.depth_lateral_m, u.depth_rotation_rad
        else:
            tz = max(float(translation[2]), 0.05)
            focal = float(np.sqrt(K[0, 0] * K[1, 1]))
            along, lateral, rotation = u.rgb_depth_fraction * tz, u.rgb_lateral_px * tz / focal, u.rgb_rotation_rad
        return pose_covariance(ray_covariance(translation, along, lateral), rotation)


class _StageClock:
    """Adds the seconds since the previous lap to ``into[name]`` (zeroed first; stages not reached
    stay 0)."""

    def __init__(self, into: dict[str, float]) -> None:
        into.update(dict.fromkeys(STAGES, 0.0))
        self.into = into
        self.last = time.perf_counter()

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.into[name] += now - self.last
        self.last = now
