"""Fast DDS settings for camera-sized messages.

Fast DDS's default shared-memory segment (512 KB) is smaller than one 640x480 rgb8 image (900 KB),
so images between processes on one machine travel as fragments that get lost and repaired:
measured here, 13 ms per image with reliable QoS and three images in four lost with best effort.
``config/fastdds_large_images.xml`` gives the shared-memory transport a 32 MB segment (3 ms, none
lost). Fast DDS reads the profile named by ``FASTRTPS_DEFAULT_PROFILES_FILE`` when a process
creates its first participant, so it is set before ``rclpy.init`` and passed to child processes;
a profile the user chose is never replaced.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping
from pathlib import Path

PROFILE_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"
PROFILE = "fastdds_large_images.xml"
LOCALHOST_PROFILE = "fastdds_large_images_localhost.xml"  # UDP on loopback only: tests, benchmarks


def large_image_profile(localhost: bool = True) -> Path:
    """The profile in the source tree or the installed share folder of videopose_ros."""
    name = LOCALHOST_PROFILE if localhost else PROFILE
    candidates = [Path(__file__).resolve().parents[1] / "config" / name,
                  Path(sys.prefix) / "share" / "videopose_ros" / "config" / name]
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory("videopose_ros")) / "config" / name)
    except (ImportError, LookupError, ValueError, OSError):  # no ament index in this environment
        pass
    for path in candidates:
        if path.is_file():
            return path
    raise FileNotFoundError(f"{name}: not found in {', '.join(str(p.parent) for p in candidates)}")


def large_image_environment(env: Mapping[str, str] | None = None) -> dict[str, str]:
    """``env`` (default: this process's) with the loopback large-image profile, unless one is set."""
    out = dict(os.environ if env is None else env)
    out.setdefault(PROFILE_ENV, str(large_image_profile(localhost=True)))
    return out


def use_large_image_transport() -> None:
    """Set the loopback large-image profile for this process (before its first participant)."""
    os.environ.setdefault(PROFILE_ENV, str(large_image_profile(localhost=True)))
