"""Camera inputs: Image <-> RGB / depth arrays, CameraInfo -> intrinsics, Odometry -> camera pose.

Every function reads fields through numpy, so rclpy and rosbags messages work alike; anything
inconsistent (unknown encoding, a size that disagrees with the data, a non-finite pose) raises
``MessageError`` with what is wrong.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from msg_adapters.types import MessageTypes
from videopose_ros.geometry import matrix_to_quat, quat_to_matrix

#: Colour encodings the node accepts: channels and the OpenCV conversion to RGB (None: already RGB).
COLOUR_ENCODINGS = {"rgb8": (3, None), "bgr8": (3, cv2.COLOR_BGR2RGB), "rgba8": (4, cv2.COLOR_RGBA2RGB),
                    "bgra8": (4, cv2.COLOR_BGRA2RGB), "mono8": (1, cv2.COLOR_GRAY2RGB)}
DEPTH_ENCODINGS = ("16UC1", "32FC1")


class MessageError(ValueError):
    """A message that cannot be converted; the text says why."""


def _rows(msg: Any, bytes_per_pixel: int) -> np.ndarray:
    """The image's pixel bytes as (H, W * bytes_per_pixel), honouring ``step`` (row padding)."""
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    row = width * bytes_per_pixel
    if height <= 0 or width <= 0:
        raise MessageError(f"image of size {width}x{height}")
    if step < row:
        raise MessageError(f"step {step} is shorter than a row of {width} pixels x {bytes_per_pixel} bytes")
    data = np.frombuffer(msg.data, dtype=np.uint8)  # a view: rclpy's array, rosbags' ndarray or bytes
    if data.size < step * (height - 1) + row:
        raise MessageError(f"{data.size} data bytes for {height} rows of step {step} ({msg.encoding} {width}x{height})")
    if data.size >= step * height:
        return data[: step * height].reshape(height, step)[:, :row]
    padded = np.zeros(step * height, dtype=np.uint8)  # the last row may omit its padding
    padded[: data.size] = data
    return padded.reshape(height, step)[:, :row]


def image_from_cdr(raw: bytes) -> Any:
    """An Image from its serialized (CDR) bytes, read by rosbags: the pixels stay a view of
    ``raw``. A live node that subscribes to images raw skips rclpy's conversion of each image
    into Python objects (about 1 ms per 640x480 frame on these cores)."""
    from msg_adapters.typestore import bag_typestore

    try:
        return bag_typestore().deserialize_cdr(raw, "sensor_msgs/msg/Image")
    except Exception as exc:  # rosbags raises assorted errors on truncated or foreign bytes
        raise MessageError(f"not a serialized sensor_msgs/msg/Image ({exc.__class__.__name__}: {exc})") from exc


def image_to_rgb(msg: Any) -> np.ndarray:
    """H x W x 3 uint8 RGB from an Image in rgb8, bgr8, rgba8, bgra8 or mono8: one pass over the
    pixels at most (an unpadded rgb8 image is a view of the message's buffer, not a copy)."""
    encoding = str(msg.encoding)
    if encoding not in COLOUR_ENCODINGS:
        raise MessageError(f"unsupported image encoding {encoding!r} (supported: {', '.join(COLOUR_ENCODINGS)})")
    channels, conversion = COLOUR_ENCODINGS[encoding]
    pixels = _rows(msg, channels).reshape(int(msg.height), int(msg.width), channels)
    if conversion is None:
        return np.ascontiguousarray(pixels)
    return cv2.cvtColor(np.ascontiguousarray(pixels), conversion)


def rgb_to_image(types: MessageTypes, rgb: np.ndarray, header: Any, encoding: str = "rgb8") -> Any:
    """An Image in rgb8 or bgr8 from H x W x 3 uint8 RGB."""
    if encoding not in ("rgb8", "bgr8"):
        raise MessageError(f"can write rgb8 or bgr8, not {encoding!r}")
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise MessageError(f"expected H x W x 3 uint8, got {rgb.dtype} {rgb.shape}")
    pixels = rgb if encoding == "rgb8" else rgb[..., ::-1]
    h, w = rgb.shape[:2]
    return types.new("sensor_msgs/msg/Image", header=header, height=h, width=w, encoding=encoding,
                     is_bigendian=0, step=3 * w, data=types.numbers(np.ascontiguousarray(pixels).reshape(-1), np.uint8))


def depth_to_metres(msg: Any) -> np.ndarray:
    """H x W float32 metres (0 where unknown) from a 16UC1 (millimetres) or 32FC1 (metres) Image."""
    encoding = str(msg.encoding)
    if encoding not in DEPTH_ENCODINGS:
        raise MessageError(f"unsupported depth encoding {encoding!r} (supported: 16UC1 in mm, 32FC1 in m)")
    size = 2 if encoding == "16UC1" else 4
    order = ">" if int(msg.is_bigendian) else "<"
    raw = _rows(msg, size).copy().view(f"{order}u2" if size == 2 else f"{order}f4").reshape(int(msg.height),
                                                                                           int(msg.width))
    if size == 2:
        return raw.astype(np.float32) / 1000.0
    depth = raw.astype(np.float32)
    depth[~np.isfinite(depth) | (depth < 0)] = 0.0
    return depth


def metres_to_depth_image(types: MessageTypes, depth: np.ndarray, header: Any) -> Any:
    """A 16UC1 Image in millimetres (REP 118) from float metres; 0 stays unknown."""
    depth = np.asarray(depth, dtype=np.float32)
    if depth.ndim != 2:
        raise MessageError(f"depth must be H x W, got shape {depth.shape}")
    scaled = depth * np.float32(1000.0)
    scaled[~np.isfinite(scaled)] = 0.0
    mm = np.rint(np.clip(scaled, 0.0, 65535.0, out=scaled), out=scaled).astype("<u2")
    h, w = depth.shape
    return types.new("sensor_msgs/msg/Image", header=header, height=h, width=w, encoding="16UC1", is_bigendian=0,
                     step=2 * w, data=types.numbers(mm.view(np.uint8).reshape(-1), np.uint8))


@dataclass(frozen=True)
class CameraModel:
    K: np.ndarray  # 3 x 3
    distortion: np.ndarray  # the D coefficients (empty when none)
    distortion_model: str
    width: int
    height: int


def camera_info_to_model(msg: Any, rectified: bool = False) -> CameraModel:
    """Intrinsics of a CameraInfo: K, or the left 3 x 3 of P when the images are rectified."""
    width, height = int(msg.width), int(msg.height)
    if width <= 0 or height <= 0:
        raise MessageError(f"camera_info has size {width}x{height}")
    if rectified:
        P = np.asarray(msg.p, dtype=np.float64).reshape(3, 4)
        K = P[:, :3].copy()
    else:
        K = np.asarray(msg.k, dtype=np.float64).reshape(3, 3)
    if not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0 or K[2, 2] != 1.0:
        raise MessageError(f"camera_info {'P' if rectified else 'K'} is not a camera matrix: {K.tolist()}")
    return CameraModel(K, np.asarray(msg.d, dtype=np.float64).copy(), str(msg.distortion_model), width, height)


def model_to_camera_info(types: MessageTypes, K: np.ndarray, width: int, height: int, header: Any) -> Any:
    """A CameraInfo of an undistorted pinhole camera (D empty, R identity, P = [K | 0])."""
    K = np.asarray(K, dtype=np.float64).reshape(3, 3)
    P = np.concatenate([K, np.zeros((3, 1))], axis=1)
    return types.new("sensor_msgs/msg/CameraInfo", header=header, height=height, width=width,
                     distortion_model="plumb_bob", d=types.numbers(np.zeros(5), np.float64),
                     k=K.reshape(-1).copy(), r=np.eye(3).reshape(-1), p=P.reshape(-1))


def check_image_matches(width: int, height: int, camera: CameraModel) -> None:
    if (width, height) != (camera.width, camera.height):
        raise MessageError(f"image is {width}x{height} but camera_info says {camera.width}x{camera.height}")


def xyzw_to_wxyz(q: Any) -> np.ndarray:
    """A geometry_msgs Quaternion (x, y, z, w) as the core's (w, x, y, z)."""
    return np.array([float(q.w), float(q.x), float(q.y), float(q.z)])


def pose_msg_to_matrix(pose: Any) -> np.ndarray:
    """4 x 4 from a geometry_msgs Pose; a non-finite or zero quaternion is an error."""
    q = xyzw_to_wxyz(pose.orientation)
    t = np.array([float(pose.position.x), float(pose.position.y), float(pose.position.z)])
    norm = float(np.linalg.norm(q))
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(t))) or norm < 1e-6:
        raise MessageError(f"pose is not finite or its quaternion is zero: t={t.tolist()} q(wxyz)={q.tolist()}")
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = quat_to_matrix(q / norm), t
    return out


def pose_msg(types: MessageTypes, translation: np.ndarray, quaternion: np.ndarray) -> Any:
    """A geometry_msgs Pose from a translation (3,) and a quaternion (w, x, y, z), written x, y, z, w."""
    w, x, y, z = (float(v) for v in quaternion)
    return types.new("geometry_msgs/msg/Pose",
                     position=types.new("geometry_msgs/msg/Point", x=float(translation[0]), y=float(translation[1]),
                                        z=float(translation[2])),
                     orientation=types.new("geometry_msgs/msg/Quaternion", x=x, y=y, z=z, w=w))


def matrix_to_pose_msg(types: MessageTypes, matrix: np.ndarray) -> Any:
    """A geometry_msgs Pose from a 4 x 4 transform."""
    matrix = np.asarray(matrix, dtype=np.float64)
    return pose_msg(types, matrix[:3, 3], matrix_to_quat(matrix[:3, :3]))


def odometry_to_camera_pose(msg: Any, child_to_optical: np.ndarray | None = None) -> np.ndarray:
    """World -> camera (4 x 4) from an Odometry whose pose is its child frame in the world, with
    ``child_to_optical`` the static transform that maps camera-optical coordinates into the child
    frame (None: the child frame is the optical frame)."""
    world_from_child = pose_msg_to_matrix(msg.pose.pose)
    world_from_optical = world_from_child if child_to_optical is None else world_from_child @ child_to_optical
    R, t = world_from_optical[:3, :3], world_from_optical[:3, 3]
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = R.T, -R.T @ t
    return out


def camera_pose_to_odometry(types: MessageTypes, world_to_camera: np.ndarray, header: Any,
                            child_frame_id: str) -> Any:
    """An Odometry of the camera: its pose in the world (the inverse of world -> camera)."""
    T = np.asarray(world_to_camera, dtype=np.float64)
    world_from_camera = np.eye(4)
    world_from_camera[:3, :3], world_from_camera[:3, 3] = T[:3, :3].T, -T[:3, :3].T @ T[:3, 3]
    pose = types.new("geometry_msgs/msg/PoseWithCovariance", pose=matrix_to_pose_msg(types, world_from_camera),
                     covariance=np.zeros(36))
    return types.new("nav_msgs/msg/Odometry", header=header, child_frame_id=child_frame_id, pose=pose)
