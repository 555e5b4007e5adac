"""``videopose play``: publish a bag's topics over DDS with their recorded timing and types (a
small stand-in for ``ros2 bag play``, which does not install from pip). Messages go out as the
bag's serialized bytes, so nothing is re-encoded; ``/clock`` follows the bag time on request.
With ``preload`` the chosen topics are read and decompressed before playback starts: reading a
zstd bag costs about 7 ms of CPU per 640x480 frame, which a camera driver does not spend and
which would otherwise share the cores with the node under test."""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

from bags.reader import BagError, bag_path
from msg_adapters.typestore import bag_typestore


def _message_class(msgtype: str) -> type:
    package, kind, name = msgtype.split("/")
    try:
        return getattr(importlib.import_module(f"{package}.{kind}"), name)
    except (ImportError, AttributeError) as exc:
        raise BagError(f"message type {msgtype} is not available to rclpy here") from exc


def play(path: str | Path, node: object, rate: float = 1.0, loop: bool = False, clock: bool = False,
         topics: Sequence[str] | None = None, qos_depth: int = 10, stop: object = None,
         before_publish: Callable[[str, int], None] | None = None, wait_for: Sequence[str] = (),
         wait_timeout_s: float = 20.0, preload: bool = False) -> int:
    """Publish the bag through ``node`` (an rclpy Node); returns the number of messages sent.

    ``stop`` is an optional ``threading.Event`` that ends playback early; ``before_publish(topic,
    bag_time_ns)`` is called right before each message goes out, when a camera driver would stamp
    it (for latency measurements);
    playback starts once each topic of ``wait_for`` has a subscriber (DDS discovery takes a moment,
    and what is published before it completes is lost); ``preload`` holds the played messages in
    memory from the start (they are read once, also when looping)."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosbags.highlevel import AnyReader
    from rosgraph_msgs.msg import Clock

    if rate <= 0:
        raise ValueError(f"rate must be positive, got {rate}")
    path = bag_path(path)
    qos = QoSProfile(depth=qos_depth, reliability=ReliabilityPolicy.RELIABLE)
    sent = 0
    try:
        with AnyReader([path], default_typestore=bag_typestore()) as reader:
            connections = [c for c in reader.connections if topics is None or c.topic in topics]
            if topics:
                missing = set(topics) - {c.topic for c in connections}
                if missing:
                    raise BagError(f"{path}: no topics {sorted(missing)} (it has {sorted(reader.topics)})")
            publishers = {c.topic: node.create_publisher(_message_class(c.msgtype), c.topic, qos) for c in connections}
            clock_pub = node.create_publisher(Clock, "/clock", 10) if clock else None

            def read() -> Iterator[tuple[str, int, bytes]]:
                return ((c.topic, t, bytes(raw)) for c, t, raw in reader.messages(connections=connections))

            loaded = list(read()) if preload else None
            deadline = time.monotonic() + wait_timeout_s
            while any(publishers[t].get_subscription_count() == 0 for t in wait_for if t in publishers):
                if time.monotonic() > deadline:
                    raise BagError(f"no subscriber for {[t for t in wait_for if t in publishers]} after "
                                   f"{wait_timeout_s:.0f} s")
                time.sleep(0.05)
            time.sleep(0.5)  # let subscribers discover the publishers
            while True:
                start_wall, start_bag = time.monotonic(), None
                for topic, timestamp, raw in loaded if loaded is not None else read():
                    if stop is not None and stop.is_set():
                        return sent
                    start_bag = timestamp if start_bag is None else start_bag
                    due = start_wall + (timestamp - start_bag) / 1e9 / rate
                    delay = due - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                    if clock_pub is not None:
                        message = Clock()
                        message.clock.sec, message.clock.nanosec = divmod(timestamp, 1_000_000_000)
                        clock_pub.publish(message)
                    if before_publish is not None:
                        before_publish(topic, timestamp)
                    publishers[topic].publish(raw)
                    sent += 1
                if not loop:
                    return sent
    except BagError:
        raise
    except Exception as exc:  # rosbags' reader errors for damaged files
        raise BagError(f"{path}: not a readable bag ({exc.__class__.__name__}: {exc})") from exc
