"""The parameter file the package installs (config/pose_node.yaml) states the node's declared
defaults, so that a user who starts from it runs the defaults the README documents."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
DOMAIN = 91


def test_the_parameter_file_holds_every_declared_parameter_at_its_default(monkeypatch: pytest.MonkeyPatch) -> None:
    import rclpy
    from rclpy.node import Node

    from videopose_ros.pose_node import PoseNode

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    stated = yaml.safe_load((REPO / "config" / "pose_node.yaml").read_text())["/**"]["ros__parameters"]
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    try:
        node = Node("parameter_file_probe", context=context)
        PoseNode._declare_parameters(node)  # the declarations alone: no model is loaded
        declared = {name: parameter.value for name, parameter in node.get_parameters_by_prefix("").items()
                    if name not in ("use_sim_time", "start_type_description_service")}  # rclpy's own
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    assert set(stated) == set(declared)
    for name, value in declared.items():
        expected = list(value) if isinstance(value, (list, tuple)) else value
        assert stated[name] == expected, f"{name}: the file says {stated[name]!r}, the node declares {value!r}"
