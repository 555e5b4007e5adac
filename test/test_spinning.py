"""A node's spin ends quietly when a signal shuts its context down, even in rclpy's wait-set race."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node

from videopose_ros.spinning import spin_until_shutdown


@pytest.fixture()
def node(monkeypatch: pytest.MonkeyPatch) -> Iterator[Node]:
    monkeypatch.setenv("ROS_DOMAIN_ID", "76")
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    context = Context()
    rclpy.init(context=context)
    node = Node("spin_probe", context=context)
    yield node
    node.destroy_node()
    if context.ok():
        rclpy.shutdown(context=context)


def _racing_spin(executor: SingleThreadedExecutor) -> None:
    """A signal's shutdown between the executor's check of its context and its wait set: the
    wait set is then built on a shut-down context, as the executor does on every spin."""
    context = executor.context
    rclpy.shutdown(context=context)
    with context.handle:
        _rclpy.WaitSet(0, 0, 0, 0, 0, 0, context.handle)


def test_the_race_raises_rclpys_error(node: Node) -> None:
    with pytest.raises(RuntimeError, match="context is not valid"):  # what a plain rclpy.spin meets
        _racing_spin(SingleThreadedExecutor(context=node.context))


def test_a_shutdown_during_the_wait_set_build_ends_the_spin(node: Node, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(SingleThreadedExecutor, "spin", _racing_spin)
    spin_until_shutdown(node)  # returns, no error
    assert not node.context.ok()


def test_a_shutdown_from_a_callback_ends_the_spin(node: Node) -> None:
    node.create_timer(0.01, lambda: rclpy.shutdown(context=node.context))
    spin_until_shutdown(node)
    assert not node.context.ok()


def test_an_error_of_a_live_context_is_raised(node: Node, monkeypatch: pytest.MonkeyPatch) -> None:
    def failing_spin(_: SingleThreadedExecutor) -> None:
        raise RuntimeError("something else broke")

    monkeypatch.setattr(SingleThreadedExecutor, "spin", failing_spin)
    with pytest.raises(RuntimeError, match="something else broke"):
        spin_until_shutdown(node)
