"""What a benchmark ran on: the CPU model, its cores and the instruction sets that decide which
precision is fast (bf16 pays only with AVX512-BF16 or AMX; int8 needs VNNI), so that timings from
two machines are never read as one."""

from __future__ import annotations

import os
import platform
from pathlib import Path

from videopose_ros.backends.names import available_cores

#: CPU flags (as /proc/cpuinfo names them) that change which backend and precision is fastest.
SPEED_FLAGS = ("avx2", "avx512f", "avx512_vnni", "avx512_bf16", "amx_bf16", "amx_int8")


def cpu_description(cpuinfo: str | None = None) -> dict[str, object]:
    """The model name and the SPEED_FLAGS present, read from ``cpuinfo`` (default: /proc/cpuinfo;
    where there is none, the platform's processor string and no flags)."""
    if cpuinfo is None:
        path = Path("/proc/cpuinfo")
        cpuinfo = path.read_text() if path.is_file() else ""
    fields: dict[str, str] = {}
    for line in cpuinfo.splitlines():
        key, sep, value = line.partition(":")
        if sep:
            fields.setdefault(key.strip(), value.strip())
    flags = set(fields.get("flags", "").split())
    return {"cpu": fields.get("model name") or platform.processor() or platform.machine(),
            "cpu_flags": [flag for flag in SPEED_FLAGS if flag in flags]}


def machine_info() -> dict[str, object]:
    """This machine, for a benchmark's JSON."""
    return {**cpu_description(), "cpu_count": os.cpu_count(), "cores_available": available_cores()}
