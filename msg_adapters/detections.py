"""Detections and poses: vision_msgs Detection2DArray -> external boxes, object poses ->
Detection3DArray / PoseArray / PoseStamped / TFMessage / MarkerArray, LabelInfo, and back from
Detection3DArray for ground truth in bags.

Boxes: a BoundingBox2D has a centre and a full size in pixels; the engine's boxes are edges
x1 y1 x2 y2, so x1 = cx - size_x / 2. Quaternions go (w, x, y, z) <-> (x, y, z, w) here.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from msg_adapters.sensors import MessageError, matrix_to_pose_msg, pose_msg, pose_msg_to_matrix
from msg_adapters.types import MessageTypes
from videopose_ros.inference.frames import ExternalBox, ObjectPose


def detection2d_array_to_boxes(msg: Any) -> list[ExternalBox]:
    """External boxes from a Detection2DArray: per detection, its best hypothesis (class_id =
    class name) and score; a detection without hypotheses or with a non-positive size is an error."""
    boxes = []
    for index, det in enumerate(msg.detections):
        if not det.results:
            raise MessageError(f"detection {index} has no class hypothesis")
        best = max(det.results, key=lambda r: float(r.hypothesis.score))
        cx, cy = float(det.bbox.center.position.x), float(det.bbox.center.position.y)
        w, h = float(det.bbox.size_x), float(det.bbox.size_y)
        if not (w > 0 and h > 0 and np.isfinite([cx, cy, w, h]).all()):
            raise MessageError(f"detection {index} has box centre ({cx}, {cy}) size {w} x {h}")
        boxes.append(ExternalBox(str(best.hypothesis.class_id),
                                 np.array([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2]),
                                 float(best.hypothesis.score)))
    return boxes


def _hypothesis(types: MessageTypes, class_name: str, score: float, pose: Any,
                covariance: np.ndarray | None = None) -> Any:
    """``covariance``: 6 x 6 over x y z and rotation about x y z (None: all zero, as for ground truth)."""
    values = np.zeros(36) if covariance is None else np.ascontiguousarray(covariance, dtype=np.float64).reshape(36)
    return types.new("vision_msgs/msg/ObjectHypothesisWithPose",
                     hypothesis=types.new("vision_msgs/msg/ObjectHypothesis", class_id=class_name, score=float(score)),
                     pose=types.new("geometry_msgs/msg/PoseWithCovariance", pose=pose, covariance=values))


def boxes_to_detection2d_array(types: MessageTypes, header: Any, class_names: Sequence[str],
                               boxes: np.ndarray, scores: Sequence[float] | None = None,
                               ids: Sequence[str] | None = None) -> Any:
    """A Detection2DArray of edge boxes (N, 4) with their class names (scores default 1, ids
    default the class names)."""
    detections = []
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    for i, (name, box) in enumerate(zip(class_names, boxes, strict=True)):
        center = types.new("vision_msgs/msg/Pose2D",
                           position=types.new("vision_msgs/msg/Point2D", x=float(box[0] + box[2]) / 2,
                                              y=float(box[1] + box[3]) / 2), theta=0.0)
        bbox = types.new("vision_msgs/msg/BoundingBox2D", center=center, size_x=float(box[2] - box[0]),
                         size_y=float(box[3] - box[1]))
        score = 1.0 if scores is None else float(scores[i])
        detections.append(types.new("vision_msgs/msg/Detection2D", header=header,
                                    results=[_hypothesis(types, name, score, types.new("geometry_msgs/msg/Pose"))],
                                    bbox=bbox, id=name if ids is None else ids[i]))
    return types.new("vision_msgs/msg/Detection2DArray", header=header, detections=detections)


def _vector(types: MessageTypes, xyz: Sequence[float]) -> Any:
    return types.new("geometry_msgs/msg/Vector3", x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))


def _object_pose_msg(types: MessageTypes, pose: ObjectPose) -> Any:
    """The Pose of an object from the quaternion the engine already computed (converting its
    matrix again would cost about 0.1 ms per object and message)."""
    return pose_msg(types, pose.translation, pose.quaternion)


def detection3d(types: MessageTypes, header: Any, class_name: str, matrix: np.ndarray, score: float,
                extent: Sequence[float], object_id: str) -> Any:
    """One Detection3D: class name and score, the object->camera pose (4 x 4), the object's extents."""
    return _detection3d(types, header, class_name, matrix_to_pose_msg(types, matrix), score, extent, object_id)


def _detection3d(types: MessageTypes, header: Any, class_name: str, pose: Any, score: float,
                 extent: Sequence[float], object_id: str, covariance: np.ndarray | None = None) -> Any:
    bbox = types.new("vision_msgs/msg/BoundingBox3D", center=pose, size=_vector(types, extent))
    results = [_hypothesis(types, class_name, score, pose, covariance)]
    return types.new("vision_msgs/msg/Detection3D", header=header, results=results, bbox=bbox, id=object_id)


def poses_to_detection3d_array(types: MessageTypes, header: Any, poses: Sequence[ObjectPose],
                               extents: dict[str, np.ndarray]) -> Any:
    """The node's ``~/detections``: per object class name, score, pose with its covariance, extents;
    id = track id."""
    detections = [_detection3d(types, header, p.class_name, _object_pose_msg(types, p), p.score,
                               extents.get(p.class_name, (0, 0, 0)), str(p.track_id), p.covariance) for p in poses]
    return types.new("vision_msgs/msg/Detection3DArray", header=header, detections=detections)


@dataclass(frozen=True)
class LabelledPose:
    """An object read back from a Detection3DArray."""

    class_name: str
    object_id: str
    matrix: np.ndarray  # 4 x 4 object -> camera
    score: float
    extent: np.ndarray
    covariance: np.ndarray  # 6 x 6, as the message carries it


def detection3d_array_to_poses(msg: Any) -> list[LabelledPose]:
    out = []
    for index, det in enumerate(msg.detections):
        if not det.results:
            raise MessageError(f"3D detection {index} has no class hypothesis")
        best = max(det.results, key=lambda r: float(r.hypothesis.score))
        size = det.bbox.size
        covariance = np.asarray(best.pose.covariance, dtype=np.float64)
        if covariance.size != 36:
            raise MessageError(f"3D detection {index}: covariance of {covariance.size} values, 36 wanted")
        out.append(LabelledPose(str(best.hypothesis.class_id), str(det.id), pose_msg_to_matrix(best.pose.pose),
                                float(best.hypothesis.score), np.array([size.x, size.y, size.z], dtype=np.float64),
                                covariance.reshape(6, 6)))
    return out


def poses_to_pose_array(types: MessageTypes, header: Any, poses: Sequence[ObjectPose]) -> Any:
    return types.new("geometry_msgs/msg/PoseArray", header=header,
                     poses=[_object_pose_msg(types, p) for p in poses])


def pose_to_pose_stamped(types: MessageTypes, header: Any, pose: ObjectPose) -> Any:
    return types.new("geometry_msgs/msg/PoseStamped", header=header, pose=_object_pose_msg(types, pose))


def child_frame(pose: ObjectPose) -> str:
    """The TF frame of an object: ``<class_name>_<track id>``."""
    return f"{pose.class_name}_{pose.track_id}"


def poses_to_tf_message(types: MessageTypes, header: Any, poses: Sequence[ObjectPose]) -> Any:
    """Camera optical frame (the header's frame) -> ``<class_name>_<instance>`` per object."""
    transforms = []
    for p in poses:
        m = _object_pose_msg(types, p)
        transform = types.new("geometry_msgs/msg/Transform",
                              translation=_vector(types, (m.position.x, m.position.y, m.position.z)),
                              rotation=m.orientation)
        transforms.append(types.new("geometry_msgs/msg/TransformStamped", header=header, child_frame_id=child_frame(p),
                                    transform=transform))
    return types.new("tf2_msgs/msg/TFMessage", transforms=transforms)


def label_info(types: MessageTypes, header: Any, classes: Sequence[str], threshold: float) -> Any:
    """Class id -> name (0 = background, as the label head numbers them)."""
    class_map = [types.new("vision_msgs/msg/VisionClass", class_id=0, class_name="background")]
    class_map += [types.new("vision_msgs/msg/VisionClass", class_id=i + 1, class_name=n) for i, n in enumerate(classes)]
    return types.new("vision_msgs/msg/LabelInfo", header=header, class_map=class_map, threshold=float(threshold))


def _colour(types: MessageTypes, class_id: int) -> Any:
    hue = (class_id * 0.618034) % 1.0
    r, g, b = (float(np.clip(abs(hue * 6 - k) - 1, 0, 1)) for k in (3, 2, 4))
    return types.new("std_msgs/msg/ColorRGBA", r=1.0 - r, g=g, b=b, a=0.8)


def poses_to_marker_array(types: MessageTypes, header: Any, poses: Sequence[ObjectPose],
                          extents: dict[str, np.ndarray], stale_ids: Sequence[int] = (),
                          namespace: str = "videopose") -> Any:
    """A box per object at its pose, sized by its extents, and a text with class, instance and
    score; markers of ``stale_ids`` (objects no longer seen) are deleted."""
    markers = []
    for p in poses:
        pose = _object_pose_msg(types, p)  # messages are not shared: the text marker gets its own
        size = _vector(types, extents.get(p.class_name, (0.05,) * 3))
        markers.append(types.new("visualization_msgs/msg/Marker", header=header, ns=namespace, id=2 * p.track_id,
                                 type=1, action=0, pose=pose, scale=size, color=_colour(types, p.class_id)))
        text_pose = _object_pose_msg(types, p)
        markers.append(types.new("visualization_msgs/msg/Marker", header=header, ns=namespace, id=2 * p.track_id + 1,
                                 type=9, action=0, pose=text_pose, scale=_vector(types, (0.0, 0.0, 0.03)),
                                 color=types.new("std_msgs/msg/ColorRGBA", r=1.0, g=1.0, b=1.0, a=1.0),
                                 text=f"{p.class_name} #{p.track_id} {p.score:.2f}"))
    for track_id in stale_ids:
        for marker_id in (2 * track_id, 2 * track_id + 1):
            markers.append(types.new("visualization_msgs/msg/Marker", header=header, ns=namespace, id=marker_id,
                                     action=2))
    return types.new("visualization_msgs/msg/MarkerArray", markers=markers)
