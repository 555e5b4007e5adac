"""A stand-in for ``pose_node`` that answers every image at once with an empty Detection3DArray
carrying the image's header: the same topics, command line and DDS path, without pairing or
inference. ``bench --node`` plays a bag into it to measure the transport floor, the latency that
no node over DDS can go below on this machine."""

from __future__ import annotations

import rclpy
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image
from vision_msgs.msg import Detection2DArray, Detection3DArray, LabelInfo

from msg_adapters.sensors import image_from_cdr
from msg_adapters.types import RclpyTypes, header, stamp_ns
from videopose_ros.spinning import spin_until_shutdown

NAME = "pose_node"  # answers where the live replay listens for pose_node


class EchoNode(Node):
    def __init__(self) -> None:
        super().__init__(NAME, allow_undeclared_parameters=True,
                         automatically_declare_parameters_from_overrides=True)  # takes pose_node's -p
        self.types = RclpyTypes()
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.output = self.create_publisher(Detection3DArray, "~/detections", 10)
        self.create_subscription(Image, "image", self._on_image, reliable, raw=True)  # read as pose_node reads it
        for kind, topic in ((CameraInfo, "camera_info"), (Odometry, "odom"), (Detection2DArray, "detections")):
            self.create_subscription(kind, topic, lambda _msg: None, reliable)  # subscribed as pose_node is
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                             reliability=ReliabilityPolicy.RELIABLE)
        self.create_publisher(LabelInfo, "~/label_info", latched).publish(LabelInfo())  # "ready"

    def _on_image(self, raw: bytes) -> None:
        received = image_from_cdr(raw).header
        self.output.publish(Detection3DArray(header=header(self.types, stamp_ns(received), received.frame_id)))


def main(argv: list[str] | None = None) -> None:
    rclpy.init(args=argv)
    node = EchoNode()
    try:
        spin_until_shutdown(node)
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


if __name__ == "__main__":
    main()
