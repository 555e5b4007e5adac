"""The package builds as a ROS 2 workspace builds it, with executables where `ros2 run` looks."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def test_package_xml_is_a_valid_format_3_ament_python_manifest() -> None:
    from catkin_pkg.package import parse_package

    package = parse_package(str(REPO / "package.xml"))
    assert package.package_format == 3 and package.name == "videopose_ros"
    assert package.get_build_type() == "ament_python"
    depends = {d.name for d in package.exec_depends}
    assert {"rclpy", "sensor_msgs", "geometry_msgs", "nav_msgs", "std_msgs", "std_srvs", "visualization_msgs",
            "diagnostic_msgs", "vision_msgs", "tf2_msgs"} <= depends


@pytest.mark.slow
def test_colcon_build_installs_executables_under_lib_package(tmp_path: Path) -> None:
    colcon = shutil.which("colcon", path=str(Path(sys.executable).parent))
    assert colcon, "colcon is installed by requirements.txt"
    source = tmp_path / "src" / "videopose_ros"
    shutil.copytree(REPO, source, ignore=shutil.ignore_patterns(".venv", ".git", "build", "install", "log",
                                                               "__pycache__", "*.egg-info", ".pytest_cache", "out"))
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
    subprocess.run(
        [colcon, "--log-base", str(tmp_path / "log"), "build", "--base-paths", str(tmp_path / "src"),
         "--build-base", str(tmp_path / "build"), "--install-base", str(tmp_path / "install")],
        cwd=tmp_path, env=env, check=True, capture_output=True, text=True,
    )
    prefix = tmp_path / "install" / "videopose_ros"
    for executable in ("pose_node", "videopose"):
        path = prefix / "lib" / "videopose_ros" / executable
        assert path.is_file() and os.access(path, os.X_OK), path
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / "videopose_ros").is_file()
    assert (prefix / "share" / "videopose_ros" / "package.xml").is_file()
    assert list((prefix / "share" / "videopose_ros" / "config").glob("*.yaml"))
    # the installed `videopose` runs from the install space
    site = next((prefix / "lib").glob("python3*/site-packages"))
    out = subprocess.run([sys.executable, str(prefix / "lib" / "videopose_ros" / "videopose"), "--help"],
                         env={**env, "PYTHONPATH": str(site)}, capture_output=True, text=True, check=True)
    assert "synth" in out.stdout
    # `ros2 run videopose_ros pose_node` looks the package up in the ament index, then runs
    # <prefix>/lib/videopose_ros/pose_node: do the same, with the parameters file it installs
    venv = Path(sys.executable).parent.parent
    index_env = {**env, "AMENT_PREFIX_PATH": f"{prefix}{os.pathsep}{venv}", "PYTHONPATH": str(site),
                 "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_DOMAIN_ID": "75"}
    lookup = ("from ament_index_python.packages import get_package_prefix; "
              "print(get_package_prefix('videopose_ros'))")
    found = subprocess.run([sys.executable, "-c", lookup], env=index_env, capture_output=True, text=True, check=True)
    node = Path(found.stdout.strip()) / "lib" / "videopose_ros" / "pose_node"
    params = prefix / "share" / "videopose_ros" / "config" / "pose_node.yaml"
    assert params.is_file()
    run = subprocess.run([sys.executable, str(node), "--ros-args", "--params-file", str(params), "-p",
                          "input_qos:=fastest"], env=index_env, capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and "input_qos must be sensor_data or reliable" in run.stderr, run.stderr


def test_videopose_console_script_is_on_the_venv_path() -> None:
    script = Path(sys.executable).parent / "videopose"
    out = subprocess.run([str(script), "synth", "--help"], capture_output=True, text=True, check=True)
    assert "--sequences" in out.stdout and "--seed" in out.stdout


def test_every_requirement_is_pinned() -> None:
    lines = [line.split("#")[0].strip() for line in (REPO / "requirements.txt").read_text().splitlines()]
    requirements = [line for line in lines if line]
    assert requirements and all("==" in line for line in requirements), requirements


def test_ros_stack_from_the_requirements_runs_a_node_on_loopback() -> None:
    """Every exec_depend of package.xml imports, and rclpy starts a node (DDS on this machine only)."""
    script = (
        "import rclpy, sensor_msgs.msg, geometry_msgs.msg, nav_msgs.msg, std_msgs.msg, std_srvs.srv, "
        "visualization_msgs.msg, diagnostic_msgs.msg\n"
        "rclpy.init()\n"
        "node = rclpy.create_node('videopose_env_check')\n"
        "pub = node.create_publisher(geometry_msgs.msg.PoseArray, 'poses', 1)\n"
        "print(node.get_fully_qualified_name(), pub.topic_name)\n"
        "node.destroy_node()\n"
        "rclpy.shutdown()\n"
    )
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_DOMAIN_ID": "71"}
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["/videopose_env_check", "/poses"]
