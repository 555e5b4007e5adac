"""Message construction for both flavours of ROS message classes.

The adapters build messages through a ``MessageTypes`` object so that the same code makes rclpy
messages (for the live node) and rosbags messages (for bags, without ROS). Reading needs no
such object: the two flavours share field names, and arrays are read through numpy.

- ``RclpyTypes()`` imports the rclpy message modules lazily (``vision_msgs/msg/Detection3D`` ->
  ``vision_msgs.msg.Detection3D``); their constructors fill unnamed fields with defaults.
- ``RosbagsTypes(typestore)`` fills unnamed fields from the typestore's field definitions (zeros,
  empty strings, empty or zero arrays, nested defaults), since rosbags' dataclasses have none.
"""

from __future__ import annotations

import array
import importlib
from collections.abc import Sequence
from typing import Any

import numpy as np

_NUMPY = {
    "bool": np.bool_, "byte": np.uint8, "char": np.uint8, "int8": np.int8, "uint8": np.uint8, "int16": np.int16,
    "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32, "int64": np.int64, "uint64": np.uint64,
    "float32": np.float32, "float64": np.float64,
}
_ARRAY_CODE = {np.dtype(np.uint8): "B", np.dtype(np.float64): "d", np.dtype(np.float32): "f",
               np.dtype(np.int32): "i", np.dtype(np.uint32): "I", np.dtype(np.uint16): "H"}


class MessageTypes:
    """Builds messages by type name, e.g. ``new("geometry_msgs/msg/Pose", position=...)``."""

    def new(self, typename: str, **fields: Any) -> Any:
        raise NotImplementedError

    def numbers(self, values: Sequence[float] | np.ndarray, dtype: type) -> Any:
        """A variable-length numeric array field in this flavour's representation."""
        raise NotImplementedError


class RclpyTypes(MessageTypes):
    def __init__(self) -> None:
        self._classes: dict[str, type] = {}

    def cls(self, typename: str) -> type:
        if typename not in self._classes:
            package, kind, name = typename.split("/")
            self._classes[typename] = getattr(importlib.import_module(f"{package}.{kind}"), name)
        return self._classes[typename]

    def new(self, typename: str, **fields: Any) -> Any:
        return self.cls(typename)(**fields)

    def numbers(self, values: Sequence[float] | np.ndarray, dtype: type) -> Any:
        data = np.ascontiguousarray(values, dtype=dtype)
        if data.dtype == np.uint8:
            return data.tobytes()
        return array.array(_ARRAY_CODE[data.dtype], data.tobytes())


class RosbagsTypes(MessageTypes):
    def __init__(self, typestore: Any) -> None:
        self.store = typestore

    def new(self, typename: str, **fields: Any) -> Any:
        try:
            _, definitions = self.store.fielddefs[typename]
        except KeyError:
            raise ValueError(f"{typename}: not a registered message type") from None
        names = {name for name, _ in definitions}
        unknown = set(fields) - names
        if unknown:
            raise ValueError(f"{typename} has no field(s) {sorted(unknown)}")
        values = {name: fields[name] if name in fields else self._default(desc) for name, desc in definitions}
        return self.store.types[typename](**values)

    def numbers(self, values: Sequence[float] | np.ndarray, dtype: type) -> Any:
        return np.ascontiguousarray(values, dtype=dtype)

    def _default(self, desc: tuple) -> Any:
        kind, detail = desc
        kind = int(kind)
        if kind == 1:  # BASE
            base = detail[0]
            if base == "string":
                return ""
            return False if base == "bool" else (0.0 if base.startswith("float") else 0)
        if kind == 2:  # NAME: a nested message
            return self.new(detail)
        inner, length = detail
        if int(inner[0]) == 1 and inner[1][0] in _NUMPY:  # numeric arrays are numpy in rosbags
            return np.zeros(length if kind == 3 else 0, dtype=_NUMPY[inner[1][0]])
        return [self._default(inner) for _ in range(length)] if kind == 3 else []


def header(types: MessageTypes, stamp_ns: int, frame_id: str) -> Any:
    """A std_msgs/Header at ``stamp_ns`` nanoseconds."""
    return types.new("std_msgs/msg/Header", stamp=stamp(types, stamp_ns), frame_id=frame_id)


def stamp(types: MessageTypes, stamp_ns: int) -> Any:
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return types.new("builtin_interfaces/msg/Time", sec=sec, nanosec=nanosec)


def stamp_ns(header_or_stamp: Any) -> int:
    """Nanoseconds of a Header (or of its Time stamp)."""
    time = getattr(header_or_stamp, "stamp", header_or_stamp)
    return int(time.sec) * 1_000_000_000 + int(time.nanosec)
