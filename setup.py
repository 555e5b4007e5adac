"""ament_python set-up of videopose_ros (pinned dependencies live in requirements.txt)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "videopose_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*", "msg_adapters", "msg_adapters.*", "bags", "bags.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", sorted(glob("config/*.yaml") + glob("config/*.xml"))),
    ],
    package_data={f"{PACKAGE}.weights": ["*.pt"]},  # the shipped trained checkpoints
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="videopose_ros developers",
    maintainer_email="videopose-ros@example.com",
    description="VideoPose 6D object pose estimation from RGB video for ROS 2 Jazzy",
    license="MIT",
    entry_points={
        "console_scripts": [
            f"videopose = {PACKAGE}.cli:main",
            f"pose_node = {PACKAGE}.pose_node:main",
        ],
    },
)
