"""Bulk decoding of any ros2 message type whose payloads share one fixed layout.

With the same array lengths and strings (joint names, frame id), every payload of a type has
the same size and the same bytes but its numbers. Walking the first payload along its message
definition gives each field's byte offset; the payloads of that size whose other bytes match
the first one's are then one structured numpy array, with no per-message Python. jointdiag
uses it for ``control_msgs/msg/JointTrajectoryControllerState`` (sensor_msgs/JointState has
its own codec, ``cdr.py``).

CDR as ROS 2 writes it (little-endian, alignment counted from after the 4-byte encapsulation
header): a primitive is aligned to its size; a string is a u32 length (with the NUL), its
bytes and the NUL; a sequence a u32 count, then its elements (the first aligned to the
element's size); a fixed array its elements only; a nested message its fields in order.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np
from mcap_ros2._dynamic import _for_each_msgdef

_BODY = 4
SIZES = {"bool": 1, "byte": 1, "char": 1, "int8": 1, "uint8": 1, "int16": 2, "uint16": 2, "int32": 4, "uint32": 4,
         "int64": 8, "uint64": 8, "float32": 4, "float64": 8}
_TIME = (("sec", "int32"), ("nanosec", "uint32"))  # builtin_interfaces Time and Duration, and ROS 1 style time


class _Unsupported(Exception):
    """A layout this walker does not read in bulk (wstring, big-endian): the general decoder takes it."""


@dataclass(frozen=True)
class FixedLayout:
    """Where each number of a payload sits; every payload of this layout has these constant bytes."""

    template: bytes  # the first payload
    arrays: dict[str, tuple[int, int, str]]  # "reference.positions" -> (offset, count, type), sequences and arrays
    scalars: dict[str, tuple[int, str]]  # "header.stamp.sec" -> (offset, type)
    variable: np.ndarray  # bool [size]: the bytes of numbers (and trailing padding), free to differ

    @property
    def size(self) -> int:
        return len(self.template)

    def constant_spans(self) -> list[tuple[int, int]]:
        m = np.concatenate([[False], ~self.variable, [False]])
        edges = np.flatnonzero(m[1:] != m[:-1])
        return list(zip(edges[::2].tolist(), edges[1::2].tolist()))

    def dtype(self, arrays: list[str], scalars: list[str]) -> np.dtype:
        """A structured dtype of one payload with the named float64 arrays and scalars at their offsets."""
        names, formats, offsets = [], [], []
        for name in scalars:
            off, typ = self.scalars[name]
            names.append(name), formats.append(np.dtype(typ).newbyteorder("<")), offsets.append(off)
        for name in arrays:
            off, count, typ = self.arrays[name]
            names.append(name), formats.append((np.dtype(typ).newbyteorder("<"), (count,))), offsets.append(off)
        return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": self.size})


def message_definitions(schema_name: str, schema_text: str) -> dict:
    """Type name (``pkg/msg/Type`` and ``pkg/Type``) -> parsed definition, for a schema and its dependencies."""
    defs: dict = {}

    def keep(name: str, short: str, msgdef) -> None:
        defs[name] = defs[short] = msgdef

    _for_each_msgdef(schema_name, schema_text, keep)
    return defs


class _Walker:
    def __init__(self, payload: bytes, defs: dict):
        self.p, self.defs = payload, defs
        self.arrays: dict[str, tuple[int, int, str]] = {}
        self.scalars: dict[str, tuple[int, str]] = {}
        self.variable = np.zeros(len(payload), bool)

    @staticmethod
    def align(pos: int, n: int) -> int:
        return pos + (-(pos - _BODY)) % n

    def count(self, pos: int) -> tuple[int, int]:
        pos = self.align(pos, 4)
        return struct.unpack_from("<I", self.p, pos)[0], pos + 4

    def string(self, pos: int) -> int:
        n, pos = self.count(pos)
        return pos + n

    def number(self, pos: int, typ: str, name: str) -> int:
        pos = self.align(pos, SIZES[typ])
        self.scalars[name] = (pos, typ)
        self.variable[pos:pos + SIZES[typ]] = True
        return pos + SIZES[typ]

    def message(self, msgdef, pos: int, path: str) -> int:
        if not msgdef.fields:
            return pos + 1  # ROS 2 gives an empty message one uint8
        for f in msgdef.fields:
            t, name = f.type, path + f.name
            n = None
            if t.is_array:
                n, pos = (t.array_size, pos) if t.is_fixed_size_array() and t.array_size is not None else self.count(pos)
            nested = None if t.is_primitive_type() else self.defs.get(f"{t.pkg_name}/{t.type}")
            if (t.is_primitive_type() and t.type in ("time", "duration")) or (nested is None and not t.is_primitive_type()
                                                                             and t.type in ("Time", "Duration")):
                for k in range(1 if n is None else n):
                    for part, typ in _TIME:
                        pos = self.number(pos, typ, f"{name}{'' if n is None else f'[{k}]'}.{part}")
            elif not t.is_primitive_type():
                if nested is None:
                    raise _Unsupported(f"no definition of {t.pkg_name}/{t.type}")
                for k in range(1 if n is None else n):
                    pos = self.message(nested, pos, f"{name}{'' if n is None else f'[{k}]'}.")
            elif t.type == "string":
                for _ in range(1 if n is None else n):
                    pos = self.string(pos)
            elif t.type in SIZES:
                if n is None:
                    pos = self.number(pos, t.type, name)
                else:
                    size = SIZES[t.type]
                    if n:
                        pos = self.align(pos, size)
                    self.arrays[name] = (pos, n, t.type)
                    self.variable[pos:pos + n * size] = True
                    pos += n * size
            else:
                raise _Unsupported(f"type {t.type}")
            if pos > len(self.p):
                raise _Unsupported("the payload is shorter than its definition")
        return pos


def fixed_layout(payload: bytes, schema_name: str, schema_text: str, defs: dict | None = None) -> FixedLayout | None:
    """The layout of ``payload`` (and of every payload equal to it but for its numbers), or None when
    this walker cannot read it in bulk (the general decoder then takes the messages)."""
    if len(payload) < _BODY or payload[1] != 1:  # CDR little-endian only
        return None
    defs = defs or message_definitions(schema_name, schema_text)
    try:
        w = _Walker(payload, defs)
        end = w.message(defs[schema_name], _BODY, "")
    except (_Unsupported, struct.error, KeyError):
        return None
    w.variable[end:] = True  # trailing padding some middlewares add: not ours to check
    return FixedLayout(bytes(payload), w.arrays, w.scalars, w.variable)

