"""Reading the project's bags offline (no DDS): the messages of each camera frame, paired by
their header stamps, as engine inputs with their ground truth."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bags import topics
from msg_adapters.detections import detection2d_array_to_boxes, detection3d_array_to_poses
from msg_adapters.sensors import (
    MessageError,
    camera_info_to_model,
    check_image_matches,
    depth_to_metres,
    image_to_rgb,
    odometry_to_camera_pose,
)
from msg_adapters.types import stamp_ns
from msg_adapters.typestore import bag_typestore
from videopose_ros.inference.frames import EngineFrame, ExternalBox


class BagError(ValueError):
    """A bag that cannot be read or lacks what is needed; the message names the bag."""


@dataclass
class BagFrame:
    """One camera frame of a bag: the engine's input and, when the bag has it, ground truth."""

    stamp_ns: int
    frame: EngineFrame
    gt_objects: list | None  # LabelledPose per object (``/ground_truth/objects``)
    gt_boxes: list[ExternalBox] | None  # ``/ground_truth/boxes``, same order and ids as the objects
    gt_ids: list[str] | None  # instance ids of ``gt_boxes``

    def engine_input(self, boxes: str) -> EngineFrame:
        """The engine's input: ROIs from the ground-truth boxes (``gt``) or from the label head."""
        return dataclasses.replace(self.frame, boxes=self.gt_boxes) if boxes == "gt" else self.frame


def bag_path(path: str | Path) -> Path:
    """A bag given as its folder or as its ``.mcap`` file."""
    path = Path(path)
    if not path.exists():
        raise BagError(f"{path}: no such bag (give the bag folder or its .mcap file)")
    return path


def custom_data(path: str | Path) -> dict[str, str]:
    """The bag's custom metadata (``videopose convert`` records the dataset root there)."""
    import yaml

    folder = bag_path(path)
    folder = folder if folder.is_dir() else folder.parent
    metadata = folder / "metadata.yaml"
    if not metadata.is_file():
        return {}
    info = (yaml.safe_load(metadata.read_text()) or {}).get("rosbag2_bagfile_information", {})
    return dict(info.get("custom_data") or {})


def _flush(stamp: int, group: dict[str, Any], camera: Any, depth: bool) -> BagFrame:
    rgb = image_to_rgb(group[topics.COLOR])
    if camera is None:
        raise MessageError(f"no camera_info before the image at {stamp} ns")
    check_image_matches(rgb.shape[1], rgb.shape[0], camera)
    pose = odometry_to_camera_pose(group[topics.ODOM]) if topics.ODOM in group else None
    objects = detection3d_array_to_poses(group[topics.GT_OBJECTS]) if topics.GT_OBJECTS in group else None
    boxes = ids = None
    if topics.GT_BOXES in group:
        msg = group[topics.GT_BOXES]
        boxes = detection2d_array_to_boxes(msg)
        ids = [str(d.id) for d in msg.detections]
    depth_image = depth_to_metres(group[topics.DEPTH]) if depth and topics.DEPTH in group else None
    engine_frame = EngineFrame(rgb, camera.K, stamp / 1e9, pose, None, depth_image)
    return BagFrame(stamp, engine_frame, objects, boxes, ids)


def read_frames(path: str | Path, depth: bool = False) -> Iterator[BagFrame]:
    """The bag's camera frames in time order. Messages pair by header stamp: a frame holds the
    image, the odometry, and the ground truth of that stamp, with the latest camera_info; with
    ``depth``, also the depth image of that stamp (decoded only then)."""
    from rosbags.highlevel import AnyReader

    path = bag_path(path)
    wanted = set(topics.TYPES) - (set() if depth else {topics.DEPTH})
    try:
        with AnyReader([path], default_typestore=bag_typestore()) as reader:
            present = {c.topic for c in reader.connections}
            if topics.COLOR not in present or topics.CAMERA_INFO not in present:
                raise BagError(f"{path}: needs {topics.COLOR} and {topics.CAMERA_INFO}; it has {sorted(present)}")
            connections = [c for c in reader.connections if c.topic in wanted]
            pending: dict[int, dict[str, Any]] = {}
            camera = None
            for connection, _, raw in reader.messages(connections=connections):
                msg = reader.deserialize(raw, connection.msgtype)
                stamp = stamp_ns(msg.header) if hasattr(msg, "header") else stamp_ns(msg.markers[0].header)
                if connection.topic == topics.CAMERA_INFO:
                    camera = camera_info_to_model(msg)
                    continue
                for old in sorted(s for s in pending if s < stamp):  # an earlier stamp is complete
                    group = pending.pop(old)
                    if topics.COLOR in group:
                        yield _flush(old, group, camera, depth)
                pending.setdefault(stamp, {})[connection.topic] = msg
            for old in sorted(pending):
                if topics.COLOR in pending[old]:
                    yield _flush(old, pending[old], camera, depth)
    except MessageError as exc:
        raise BagError(f"{path}: {exc}") from exc
    except BagError:
        raise
    except Exception as exc:  # rosbags raises its own reader errors for damaged files
        raise BagError(f"{path}: not a readable bag ({exc.__class__.__name__}: {exc})") from exc


def gt_class_boxes(frame: BagFrame, classes: list[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ground truth of a bag frame as (class ids, edge boxes, poses), objects paired with their
    boxes by class and instance id."""
    if frame.gt_objects is None or frame.gt_boxes is None or frame.gt_ids is None:
        raise BagError(f"frame at {frame.stamp_ns} ns has no ground truth ({topics.GT_OBJECTS}, {topics.GT_BOXES})")
    index = {name: i + 1 for i, name in enumerate(classes)}
    boxes = {(b.class_name, i): b.box for b, i in zip(frame.gt_boxes, frame.gt_ids, strict=True)}
    ids, edges, poses = [], [], []
    for obj in frame.gt_objects:
        if obj.class_name not in index:
            raise BagError(f"ground truth class {obj.class_name!r} is not one of the model's classes")
        key = (obj.class_name, obj.object_id)
        if key not in boxes:
            raise BagError(f"ground truth object {key} has no 2D box")
        ids.append(index[obj.class_name])
        edges.append(boxes[key])
        poses.append(obj.matrix)
    return (np.array(ids, dtype=np.int64), np.array(edges).reshape(-1, 4),
            np.array(poses).reshape(-1, 4, 4))
