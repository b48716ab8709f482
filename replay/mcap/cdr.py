"""Bulk CDR encoding and decoding of ``sensor_msgs/msg/JointState`` with numpy.

With a fixed joint set and frame id every payload has the same length and the same bytes
except the stamp and the float64 arrays, so N payloads are one structured numpy array: no
per-message Python. Layout (little-endian CDR, alignment counted from after the 4-byte
encapsulation header):

    00 01 00 00 | sec i32 | nanosec u32 | frame_id | name[] | position[] | velocity[] | effort[]

A string is a u32 length (with the NUL), its bytes and a NUL; a sequence is a u32 count,
padding to the element's alignment when it has elements, then the elements.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from functools import cached_property

import numpy as np

ENCAPSULATION_CDR_LE = b"\x00\x01\x00\x00"
_BODY = len(ENCAPSULATION_CDR_LE)


def _pad(offset: int, align: int) -> int:
    """Offset rounded up to ``align``, counted from the body start."""
    body = offset - _BODY
    return offset + (-body % align)


@dataclass(frozen=True)
class JointStateLayout:
    """Byte layout of JointState payloads with fixed names, frame id and array lengths."""

    names: tuple[str, ...]
    frame_id: str
    n_position: int
    n_velocity: int
    n_effort: int
    template: bytes  # a payload with zero stamp and zero values
    offsets: tuple[int, int, int]  # byte offset of the position, velocity and effort doubles

    @classmethod
    def build(cls, names, frame_id: str = "", n_position=None, n_velocity=None, n_effort=None):
        names = tuple(names)
        n = len(names)
        counts = [n if c is None else int(c) for c in (n_position, n_velocity, n_effort)]
        out = bytearray(ENCAPSULATION_CDR_LE) + bytes(8)  # stamp

        def put_string(s: str) -> None:
            nonlocal out
            out += bytes(_pad(len(out), 4) - len(out))
            raw = s.encode() + b"\0"
            out += struct.pack("<I", len(raw)) + raw

        put_string(frame_id)
        out += bytes(_pad(len(out), 4) - len(out))
        out += struct.pack("<I", n)
        for name in names:
            put_string(name)
        offsets = []
        for count in counts:
            out += bytes(_pad(len(out), 4) - len(out))
            out += struct.pack("<I", count)
            if count:
                out += bytes(_pad(len(out), 8) - len(out))
            offsets.append(len(out))
            out += bytes(8 * count)
        return cls(names, frame_id, *counts, template=bytes(out), offsets=tuple(offsets))

    @property
    def size(self) -> int:
        return len(self.template)

    @cached_property
    def dtype(self) -> np.dtype:
        """Structured dtype of one payload: stamp and the three arrays at their offsets."""
        names, formats, offsets = ["sec", "nanosec"], ["<i4", "<u4"], [_BODY, _BODY + 4]
        for field_name, count, offset in zip(("position", "velocity", "effort"),
                                             (self.n_position, self.n_velocity, self.n_effort), self.offsets):
            if count:
                names.append(field_name)
                formats.append(("<f8", (count,)))
                offsets.append(offset)
        return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": self.size})

    @cached_property
    def constant_spans(self) -> list[tuple[int, int]]:
        """The [start, end) byte ranges every payload of this layout shares."""
        m = np.concatenate([[False], self.constant_mask(), [False]])
        edges = np.flatnonzero(m[1:] != m[:-1])
        return list(zip(edges[::2].tolist(), edges[1::2].tolist()))

    def constant_mask(self) -> np.ndarray:
        """True for the bytes every payload of this layout shares (all but stamp and values)."""
        mask = np.ones(self.size, bool)
        mask[_BODY:_BODY + 8] = False
        for count, offset in zip((self.n_position, self.n_velocity, self.n_effort), self.offsets):
            mask[offset:offset + 8 * count] = False
        return mask

    @cached_property
    def constant_words(self) -> np.dtype:
        """The shared bytes as unaligned integer fields of a payload (see :func:`constant_words`)."""
        return constant_words(self.constant_spans, self.size)

    def matches(self, payloads: np.ndarray) -> np.ndarray:
        """Which of ``payloads`` (records of :attr:`constant_words`, any strides) have exactly this layout's bytes."""
        template = np.frombuffer(self.template, self.constant_words)[0]
        same = np.ones(len(payloads), bool)
        for name in self.constant_words.names:
            same &= payloads[name] == template[name]
        return same

    def matches_payload(self, payload: bytes) -> bool:
        """One payload (bytes) against the layout, without numpy."""
        return len(payload) == self.size and all(payload[a:b] == self.template[a:b] for a, b in self.constant_spans)


def constant_words(spans: list[tuple[int, int]], size: int) -> np.dtype:
    """The byte ranges ``spans`` of a ``size``-byte payload as unaligned integer fields, 8 bytes wide where
    they can be.

    Comparing ~15 words a payload instead of ~120 bytes makes checking a million payloads
    against a layout a few times faster.
    """
    offsets, formats = [], []
    for a, b in spans:
        at = a
        while b - at >= 8:
            offsets.append(at)
            formats.append("<u8")
            at += 8
        if at < b and b - a >= 8:  # the tail as one more word, overlapping the one before
            offsets.append(b - 8)
            formats.append("<u8")
        else:
            for width, fmt in ((4, "<u4"), (2, "<u2"), (1, "u1")):
                while b - at >= width:
                    offsets.append(at)
                    formats.append(fmt)
                    at += width
    return np.dtype({"names": [f"w{i}" for i in range(len(offsets))], "formats": formats, "offsets": offsets,
                     "itemsize": size})


def encode_joint_states(layout: JointStateLayout, stamp_ns: np.ndarray, position=None,
                        velocity=None, effort=None) -> np.ndarray:
    """N payloads as a [N, size] uint8 array; arrays are [N, J] (None: the layout's count must be 0)."""
    n = len(stamp_ns)
    rows = np.empty(n, layout.dtype)
    rows.view(np.uint8).reshape(n, layout.size)[:] = np.frombuffer(layout.template, np.uint8)
    stamp_ns = np.asarray(stamp_ns, np.int64)
    rows["sec"] = stamp_ns // 1_000_000_000
    rows["nanosec"] = stamp_ns % 1_000_000_000
    for name, values in (("position", position), ("velocity", velocity), ("effort", effort)):
        if values is not None:
            rows[name] = values
    return rows.view(np.uint8).reshape(n, layout.size)


def decode_joint_states(layout: JointStateLayout, payloads: np.ndarray) -> dict[str, np.ndarray]:
    """Inverse of :func:`encode_joint_states` for a [N, size] uint8 array of payloads."""
    rows = np.ascontiguousarray(payloads).view(layout.dtype).reshape(-1)
    out = {"stamp_ns": rows["sec"].astype(np.int64) * 1_000_000_000 + rows["nanosec"]}
    for name in ("position", "velocity", "effort"):
        if name in layout.dtype.names:
            out[name] = rows[name].astype(np.float64)
    return out
