"""An animated picture of a live run: each recorded image with the node's estimates (yellow) and
the bag's ground truth (white) drawn, written as a GIF."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bags.reader import BagError, read_frames
from msg_adapters.detections import detection3d_array_to_poses
from msg_adapters.types import stamp_ns
from msg_adapters.typestore import bag_typestore
from videopose_ros.data.shapes import class_extents
from videopose_ros.geometry import matrix_to_quat
from videopose_ros.inference.frames import ObjectPose
from videopose_ros.overlay import draw_overlay


def _estimates(recording: Path) -> dict[int, list]:
    from rosbags.highlevel import AnyReader

    out: dict[int, list] = {}
    with AnyReader([recording], default_typestore=bag_typestore()) as reader:
        connections = [c for c in reader.connections if c.topic.endswith("/detections")]
        for connection, _, raw in reader.messages(connections=connections):
            msg = reader.deserialize(raw, connection.msgtype)
            out[stamp_ns(msg.header)] = detection3d_array_to_poses(msg)
    return out


def write_gif(bag: str | Path, recording: str | Path, out: str | Path, fps: float = 10.0, scale: float = 0.5) -> Path:
    """``out`` (GIF): the bag's frames with the recorded estimates and the ground truth drawn."""
    import cv2
    from PIL import Image

    estimates = _estimates(Path(recording))
    if not estimates:
        raise BagError(f"{recording}: no pose_node detections recorded")
    extents = class_extents()
    pictures = []
    for frame in read_frames(bag):
        truth = [(o.class_name, o.matrix) for o in frame.gt_objects or []]
        poses = [ObjectPose(0, e.class_name, int(e.object_id) if e.object_id.isdigit() else 0, e.matrix[:3, :3],
                            matrix_to_quat(e.matrix[:3, :3]), e.matrix[:3, 3], np.zeros(4), e.score)
                 for e in estimates.get(frame.stamp_ns, [])]
        picture = draw_overlay(frame.frame.rgb, frame.frame.K, poses, extents, truth)
        if scale != 1.0:
            picture = cv2.resize(picture, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        pictures.append(Image.fromarray(picture))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    pictures[0].save(out, save_all=True, append_images=pictures[1:], duration=int(1000 / fps), loop=0)
    return out



