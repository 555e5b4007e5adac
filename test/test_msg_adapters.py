"""msg_adapters: round trips for every adapter with rclpy's and rosbags' message classes, a test
per rejected input, and wire compatibility between the two (and over DDS)."""

from __future__ import annotations

import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from msg_adapters.detections import (
    boxes_to_detection2d_array,
    detection2d_array_to_boxes,
    detection3d_array_to_poses,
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
    camera_pose_to_odometry,
    depth_to_metres,
    image_from_cdr,
    image_to_rgb,
    metres_to_depth_image,
    model_to_camera_info,
    odometry_to_camera_pose,
    rgb_to_image,
)
from msg_adapters.types import RclpyTypes, header, stamp_ns
from msg_adapters.typestore import bag_types, bag_typestore
from videopose_ros.geometry import make_pose, matrix_to_quat
from videopose_ros.inference.frames import ObjectPose

FLAVOURS = {"rclpy": RclpyTypes, "rosbags": bag_types}


@pytest.fixture(params=sorted(FLAVOURS))
def types(request: pytest.FixtureRequest):
    return FLAVOURS[request.param]()


def _rgb(h: int = 5, w: int = 7) -> np.ndarray:
    return np.random.default_rng(0).integers(0, 256, size=(h, w, 3), dtype=np.uint8)


def _raw_image(types, encoding: str, pixels: np.ndarray, pad: int = 0, bigendian: int = 0):
    """An Image built by hand: rows of ``pixels`` bytes plus ``pad`` bytes of padding."""
    h, w = pixels.shape[:2]
    rows = pixels.reshape(h, -1).view(np.uint8).reshape(h, -1)
    padded = np.concatenate([rows, np.full((h, pad), 7, dtype=np.uint8)], axis=1)
    return types.new("sensor_msgs/msg/Image", header=header(types, 0, "cam"), height=h, width=w, encoding=encoding,
                     is_bigendian=bigendian, step=padded.shape[1], data=types.numbers(padded.reshape(-1), np.uint8))


@pytest.mark.parametrize("encoding", ["rgb8", "bgr8"])
def test_rgb_round_trip(types, encoding: str) -> None:
    rgb = _rgb()
    msg = rgb_to_image(types, rgb, header(types, 5, "cam"), encoding)
    np.testing.assert_array_equal(image_to_rgb(msg), rgb)
    if encoding == "bgr8":
        assert np.frombuffer(bytes(msg.data), np.uint8)[0] == rgb[0, 0, 2]


def test_every_colour_encoding_with_row_padding(types) -> None:
    rgb = _rgb()
    alpha = np.full((*rgb.shape[:2], 1), 200, dtype=np.uint8)
    cases = {"rgba8": np.concatenate([rgb, alpha], -1), "bgra8": np.concatenate([rgb[..., ::-1], alpha], -1),
             "bgr8": rgb[..., ::-1].copy()}
    for encoding, pixels in cases.items():
        np.testing.assert_array_equal(image_to_rgb(_raw_image(types, encoding, pixels, pad=3)), rgb, err_msg=encoding)
    grey = rgb[..., 0].copy()
    np.testing.assert_array_equal(image_to_rgb(_raw_image(types, "mono8", grey[..., None], pad=1)),
                                  np.repeat(grey[..., None], 3, axis=2))


def test_depth_in_millimetres_and_metres_both_byte_orders(types) -> None:
    depth = np.array([[0.0, 0.5, 1.234], [2.0, 0.001, 65.535]])
    msg = metres_to_depth_image(types, depth, header(types, 0, "cam"))
    assert msg.encoding == "16UC1" and msg.step == 6
    np.testing.assert_allclose(depth_to_metres(msg), depth, atol=5e-4)
    mm = np.array([[1000, 2500]], dtype=">u2")
    np.testing.assert_allclose(depth_to_metres(_raw_image(types, "16UC1", mm, pad=2, bigendian=1)), [[1.0, 2.5]])
    metres = np.array([[1.5, np.nan, -1.0, np.inf]], dtype="<f4")
    np.testing.assert_allclose(depth_to_metres(_raw_image(types, "32FC1", metres)), [[1.5, 0.0, 0.0, 0.0]])


def test_rejected_images_say_why(types) -> None:
    rgb = _rgb()
    with pytest.raises(MessageError, match="unsupported image encoding 'yuv422'"):
        image_to_rgb(_raw_image(types, "yuv422", rgb[..., :2].copy()))
    with pytest.raises(MessageError, match="unsupported depth encoding 'rgb8'"):
        depth_to_metres(rgb_to_image(types, rgb, header(types, 0, "cam")))
    short = rgb_to_image(types, rgb, header(types, 0, "cam"))
    short.height = 9  # claims more rows than the data holds
    with pytest.raises(MessageError, match="data bytes"):
        image_to_rgb(short)
    narrow = rgb_to_image(types, rgb, header(types, 0, "cam"))
    narrow.step = 5
    with pytest.raises(MessageError, match="step 5 is shorter"):
        image_to_rgb(narrow)
    with pytest.raises(MessageError, match="H x W x 3 uint8"):
        rgb_to_image(types, rgb.astype(np.float32), header(types, 0, "cam"))


def test_camera_info_round_trip_and_rectified_p(types) -> None:
    K = np.array([[533.4, 0.0, 156.5], [0.0, 533.7, 120.4], [0.0, 0.0, 1.0]])
    msg = model_to_camera_info(types, K, 320, 240, header(types, 0, "cam"))
    model = camera_info_to_model(msg)
    np.testing.assert_array_equal(model.K, K)
    assert (model.width, model.height, model.distortion_model) == (320, 240, "plumb_bob")
    p = np.array(msg.p, dtype=float)
    p[0], p[2] = 600.0, 150.0
    msg.p = p
    np.testing.assert_array_equal(camera_info_to_model(msg, rectified=True).K[0], [600.0, 0.0, 150.0])
    msg.k = np.zeros(9)
    with pytest.raises(MessageError, match="not a camera matrix"):
        camera_info_to_model(msg)


def test_odometry_gives_world_to_camera_through_the_extrinsic(types) -> None:
    rng = np.random.default_rng(1)
    world_to_camera = make_pose(Rotation.random(random_state=2).as_matrix(), rng.normal(size=3))
    odom = camera_pose_to_odometry(types, world_to_camera, header(types, 0, "world"), "camera_optical")
    np.testing.assert_allclose(odometry_to_camera_pose(odom), world_to_camera, atol=1e-12)
    # a robot base carrying the camera: odometry is the base in the world, T_base<-optical is static
    base_from_optical = make_pose(Rotation.from_euler("xyz", [-90, 0, -90], degrees=True).as_matrix(), [0.1, 0, 0.4])
    world_from_base = make_pose(Rotation.from_euler("z", 30, degrees=True).as_matrix(), [1.0, 2.0, 0.0])
    msg = camera_pose_to_odometry(types, np.linalg.inv(world_from_base), header(types, 0, "world"), "base")
    expected = np.linalg.inv(world_from_base @ base_from_optical)
    np.testing.assert_allclose(odometry_to_camera_pose(msg, base_from_optical), expected, atol=1e-12)
    msg.pose.pose.orientation.w = float("nan")
    with pytest.raises(MessageError, match="not finite"):
        odometry_to_camera_pose(msg)


def test_detection2d_round_trip_and_bad_boxes(types) -> None:
    boxes = np.array([[9.5, 19.5, 30.5, 60.5], [0.0, 0.0, 4.0, 2.0]])
    msg = boxes_to_detection2d_array(types, header(types, 0, "cam"), ["003_cracker_box", "011_banana"], boxes,
                                     [0.9, 0.4])
    back = detection2d_array_to_boxes(msg)
    assert [b.class_name for b in back] == ["003_cracker_box", "011_banana"] and back[1].score == 0.4
    np.testing.assert_allclose(np.stack([b.box for b in back]), boxes)
    assert msg.detections[0].bbox.center.position.x == pytest.approx(20.0)
    msg.detections[1].bbox.size_x = 0.0
    with pytest.raises(MessageError, match="detection 1 has box"):
        detection2d_array_to_boxes(msg)
    msg.detections[0].results = []
    with pytest.raises(MessageError, match="no class hypothesis"):
        detection2d_array_to_boxes(msg)


def _object(track_id: int = 4) -> ObjectPose:
    R = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    return ObjectPose(3, "004_sugar_box", track_id, R, matrix_to_quat(R), np.array([0.1, -0.2, 0.9]),
                      np.array([10.0, 20.0, 50.0, 80.0]), 0.75)


def test_outputs_carry_the_pose_with_ros_quaternion_order(types) -> None:
    pose = _object()
    h = header(types, 1_700_000_000_123_000_000, "camera_optical")
    extents = {"004_sugar_box": np.array([0.09, 0.175, 0.045])}
    det = poses_to_detection3d_array(types, h, [pose], extents)
    q = det.detections[0].results[0].pose.pose.orientation
    s = np.sqrt(0.5)  # 90 degrees about z: (x, y, z, w) = (0, 0, sin 45, cos 45)
    np.testing.assert_allclose([q.x, q.y, q.z, q.w], [0.0, 0.0, s, s], atol=1e-12)
    back = detection3d_array_to_poses(det)[0]
    np.testing.assert_allclose(back.matrix, pose.matrix, atol=1e-12)
    assert (back.class_name, back.object_id, back.score) == ("004_sugar_box", "4", 0.75)
    np.testing.assert_allclose(back.extent, extents["004_sugar_box"])
    assert stamp_ns(det.header) == 1_700_000_000_123_000_000
    array = poses_to_pose_array(types, h, [pose, _object(5)])
    assert len(array.poses) == 2 and array.poses[0].position.z == pytest.approx(0.9)
    stamped = pose_to_pose_stamped(types, h, pose)
    assert stamped.header.frame_id == "camera_optical" and stamped.pose.orientation.w == pytest.approx(s)
    tf = poses_to_tf_message(types, h, [pose])
    t = tf.transforms[0]
    assert t.child_frame_id == "004_sugar_box_4" and t.header.frame_id == "camera_optical"
    assert (t.transform.translation.x, t.transform.rotation.z) == (pytest.approx(0.1), pytest.approx(s))
    info = label_info(types, h, ["002_master_chef_can", "003_cracker_box"], 0.5)
    assert [(c.class_id, c.class_name) for c in info.class_map] == [(0, "background"), (1, "002_master_chef_can"),
                                                                     (2, "003_cracker_box")]
    markers = poses_to_marker_array(types, h, [pose], extents, stale_ids=[9]).markers
    assert [(m.id, m.action) for m in markers] == [(8, 0), (9, 0), (18, 2), (19, 2)]
    assert "004_sugar_box #4 0.75" in markers[1].text and markers[0].scale.y == pytest.approx(0.175)


def test_rosbags_bytes_read_by_rclpy_and_back() -> None:
    from rclpy.serialization import deserialize_message, serialize_message
    from tf2_msgs.msg import TFMessage
    from vision_msgs.msg import Detection3DArray

    store, bags = bag_typestore(), bag_types()
    h = header(bags, 42, "cam")
    cases = ((lambda t, hh: poses_to_detection3d_array(t, hh, [_object()], {}), Detection3DArray,
              "vision_msgs/msg/Detection3DArray"),
             (lambda t, hh: poses_to_tf_message(t, hh, [_object()]), TFMessage, "tf2_msgs/msg/TFMessage"))
    for build, cls, name in cases:
        raw = store.serialize_cdr(build(bags, h), name)
        via_rclpy = deserialize_message(bytes(raw), cls)
        ours = build(RclpyTypes(), header(RclpyTypes(), 42, "cam"))
        assert via_rclpy == ours
        again = store.deserialize_cdr(serialize_message(ours), name)  # rclpy's bytes read by rosbags
        assert bytes(store.serialize_cdr(again, name)) == bytes(raw)


def test_an_image_serialized_by_rclpy_is_read_from_its_bytes_by_rosbags() -> None:
    from rclpy.serialization import serialize_message

    rgb = _rgb(48, 64)
    for encoding in ("rgb8", "bgr8"):
        sent = rgb_to_image(RclpyTypes(), rgb, header(RclpyTypes(), 1_700_000_000_500_000_000, "cam"), encoding)
        msg = image_from_cdr(serialize_message(sent))
        assert (stamp_ns(msg.header), msg.header.frame_id, msg.encoding) == (1_700_000_000_500_000_000, "cam", encoding)
        np.testing.assert_array_equal(image_to_rgb(msg), rgb)
    raw = serialize_message(sent)
    with pytest.raises(MessageError, match="not a serialized sensor_msgs/msg/Image"):
        image_from_cdr(raw[: len(raw) // 2])  # cut short: the pixel data is missing


def test_detection3d_array_and_tf_message_travel_over_dds() -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from tf2_msgs.msg import TFMessage
    from vision_msgs.msg import Detection3DArray

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=72)
    try:
        node = rclpy.create_node("adapter_dds_test", context=context)
        types = RclpyTypes()
        got: dict[str, object] = {}
        pub_d = node.create_publisher(Detection3DArray, "detections", 10)
        pub_t = node.create_publisher(TFMessage, "tf", 10)
        node.create_subscription(Detection3DArray, "detections", lambda m: got.setdefault("d", m), 10)
        node.create_subscription(TFMessage, "tf", lambda m: got.setdefault("t", m), 10)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        h = header(types, 7_000_000_001, "cam")
        deadline = time.monotonic() + 20
        while len(got) < 2 and time.monotonic() < deadline:
            pub_d.publish(poses_to_detection3d_array(types, h, [_object()], {}))
            pub_t.publish(poses_to_tf_message(types, h, [_object()]))
            executor.spin_once(timeout_sec=0.1)
        assert detection3d_array_to_poses(got["d"])[0].class_name == "004_sugar_box"
        assert got["t"].transforms[0].child_frame_id == "004_sugar_box_4"
        assert stamp_ns(got["d"].header) == 7_000_000_001
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
