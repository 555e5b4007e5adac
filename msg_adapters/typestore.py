"""The rosbags type store of the project's bags: ROS 2 Jazzy's types plus vision_msgs (and
tf2_msgs where the store lacks it), registered from the same ``.msg`` files that the ROS
interface packages are built from, so that both sides agree on every field."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Any

from msg_adapters.types import RosbagsTypes

INTERFACES = Path(__file__).resolve().parents[1] / "interfaces"
PACKAGES = ("vision_msgs", "tf2_msgs")


def msg_folder(package: str) -> Path:
    """Where ``package``'s .msg files are: the source tree's ``interfaces/``, else the package's
    share folder of a ROS install (colcon or apt), found through the ament index."""
    source = INTERFACES / package / "msg"
    if source.is_dir():
        return source
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        return Path(get_package_share_directory(package)) / "msg"
    except PackageNotFoundError as exc:
        raise FileNotFoundError(f"no .msg files for {package}: neither {source} nor an installed package") from exc


@lru_cache(maxsize=1)
def bag_typestore() -> Any:
    """rosbags' Jazzy type store with the project's interface types registered."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict[str, Any] = {}
    for package in PACKAGES:
        for path in sorted(msg_folder(package).glob("*.msg")):
            name = f"{package}/msg/{path.stem}"
            if name not in store.types:
                types.update(get_types_from_msg(path.read_text(), name))
    store.register(types)
    return store


def bag_types() -> RosbagsTypes:
    """A ``MessageTypes`` that builds rosbags messages of ``bag_typestore()``."""
    return RosbagsTypes(bag_typestore())
