"""A helper process for test_dds: publishes or receives 640x480 rgb8 images with best-effort QoS
and prints how many arrived. ``python -m test.dds_probe pub|sub COUNT``."""

from __future__ import annotations

import sys
import time

import numpy as np
import rclpy
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image

TOPIC = "/dds_probe/image"


def main() -> None:
    role, count = sys.argv[1], int(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node(f"dds_probe_{role}")
    if role == "pub":
        publisher = node.create_publisher(Image, TOPIC, qos_profile_sensor_data)
        deadline = time.monotonic() + 30
        while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)
        msg = Image(height=480, width=640, encoding="rgb8", step=1920)
        msg.data = np.random.default_rng(0).integers(0, 255, 480 * 640 * 3, dtype=np.uint8).tobytes()
        start = time.monotonic()
        for i in range(count):
            while time.monotonic() < start + i / 30:
                time.sleep(0.001)
            publisher.publish(msg)
        time.sleep(1.0)
    else:
        received = []
        node.create_subscription(Image, TOPIC, lambda m: received.append(len(m.data)), qos_profile_sensor_data)
        print("ready", flush=True)
        deadline = time.monotonic() + 15  # the publisher sends for 2 s once both are up
        while len(received) < count and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
        print(f"received {sum(1 for n in received if n == 640 * 480 * 3)}", flush=True)
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
