"""Shared fixtures: a small synthetic dataset generated once per test session."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from videopose_ros.data.synthetic import SynthConfig, generate_dataset

# Tests that start DDS participants keep their traffic on this machine.
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

SMALL = SynthConfig(sequences=2, frames=6, seed=7, width=320, height=240)


@pytest.fixture(scope="session")
def synthetic_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("ycb_synth")
    generate_dataset(root, SMALL, progress=False, workers=1)
    return root


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--runslow", action="store_true", help="also run tests marked slow (scripts/test.sh does)")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if config.getoption("--runslow"):
        return
    skip = pytest.mark.skip(reason="slow: run with --runslow (scripts/test.sh does)")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)
