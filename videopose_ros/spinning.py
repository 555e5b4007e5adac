"""Spinning a node in its ``main``: Ctrl-C and SIGTERM end it quietly.

rclpy's signal handler shuts the context down from outside the executor. When that lands while the
executor builds its wait set, the spin raises ``RCLError`` ("the given context is not valid")
instead of ``ExternalShutdownException`` (a known rclpy race, ros2/rclpy#1166); seen here as a
``pose_node`` that exited 1 on SIGTERM. Any error from a context that is still valid is raised.
"""

from __future__ import annotations

from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node


def spin_until_shutdown(node: Node) -> None:
    """Spin ``node`` on its own context until Ctrl-C, SIGTERM or ``rclpy.shutdown``."""
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:  # rclpy's RCLError is a RuntimeError
        if node.context.ok():
            raise
    finally:
        executor.remove_node(node)
