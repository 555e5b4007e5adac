"""Benchmarks name the machine they ran on: the CPU model and the flags that decide which precision
is fast, checked against a cpuinfo text and against lscpu, a second reader of the same facts."""

from __future__ import annotations

import shutil
import subprocess

import pytest

from videopose_ros.machine import SPEED_FLAGS, cpu_description, machine_info

CPUINFO = """processor\t: 0
model name\t: Example Xeon @ 2.00GHz
flags\t\t: fpu sse avx2 avx512f amx_bf16 avx512_bf16_extra

processor\t: 1
model name\t: Example Xeon @ 2.00GHz
flags\t\t: fpu sse avx2 avx512f amx_bf16
"""


def test_the_model_name_and_only_the_speed_flags_present_are_read() -> None:
    described = cpu_description(CPUINFO)
    assert described == {"cpu": "Example Xeon @ 2.00GHz", "cpu_flags": ["avx2", "avx512f", "amx_bf16"]}


@pytest.mark.skipif(shutil.which("lscpu") is None, reason="needs lscpu")
def test_this_machine_agrees_with_lscpu() -> None:
    text = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
    fields = {k.strip(): v.strip() for k, _, v in (line.partition(":") for line in text.splitlines())}
    info = machine_info()
    assert info["cpu"] == fields["Model name"]
    assert info["cpu_flags"] == [f for f in SPEED_FLAGS if f in fields.get("Flags", "").split()]
    assert info["cores_available"] <= info["cpu_count"]
