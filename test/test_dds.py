"""The large-image Fast DDS profile: found in the source tree, never replacing a user's profile,
and carrying 640x480 images whole between processes (best effort, so a fragment lost is an image lost)."""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from videopose_ros.dds import PROFILE_ENV, large_image_environment, large_image_profile

IMAGE_BYTES = 640 * 480 * 3
NS = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}


@pytest.mark.parametrize("localhost", [True, False])
def test_profiles_give_shared_memory_a_segment_larger_than_an_image(localhost: bool) -> None:
    root = ET.parse(large_image_profile(localhost)).getroot()
    shm = [d for d in root.iterfind(".//f:transport_descriptor", NS) if d.findtext("f:type", namespaces=NS) == "SHM"]
    assert len(shm) == 1 and int(shm[0].findtext("f:segment_size", namespaces=NS)) > 10 * IMAGE_BYTES
    assert root.findtext(".//f:useBuiltinTransports", namespaces=NS) == "false"
    whitelist = [a.text for a in root.iterfind(".//f:interfaceWhiteList/f:address", NS)]
    assert whitelist == (["127.0.0.1"] if localhost else [])


def test_a_profile_the_user_set_is_kept(tmp_path: Path) -> None:
    mine = str(tmp_path / "mine.xml")
    assert large_image_environment({PROFILE_ENV: mine})[PROFILE_ENV] == mine
    assert large_image_environment({})[PROFILE_ENV] == str(large_image_profile(localhost=True))


@pytest.mark.slow
def test_images_cross_processes_whole_with_the_profile() -> None:
    count = 60
    env = {**large_image_environment(), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_DOMAIN_ID": "93"}
    command = [sys.executable, "-m", "test.dds_probe"]
    receiver = subprocess.Popen([*command, "sub", str(count)], env=env, stdout=subprocess.PIPE, text=True)
    try:
        assert receiver.stdout.readline().strip() == "ready"
        subprocess.run([*command, "pub", str(count)], env=env, check=True, timeout=90)
        out, _ = receiver.communicate(timeout=60)
    finally:
        receiver.kill()
    received = int(out.strip().split()[-1])
    assert received >= 0.95 * count, f"{received} of {count} images arrived"
