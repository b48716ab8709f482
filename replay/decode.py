"""Joint messages of one topic into row-aligned numpy arrays: JointState and JTC controller states.

Both kinds give the same three fields per joint, ``position``, ``velocity`` and ``effort``:
for a ``sensor_msgs/msg/JointState`` its own arrays; for a
``control_msgs/msg/JointTrajectoryControllerState`` the set point (``reference``, or the older
``desired``) as position and velocity, and the controller's ``output.effort`` as effort.

JointState payloads are decoded in bulk when they share a fixed layout (same joints, frame
id and array lengths: the usual case), a few layouts at a time when joints come in several
orders or subsets, and by the general ``mcap_ros2`` decoder otherwise; both paths give the
same numbers (``fast=False`` forces the general one). Controller states are read the same
way, their fixed layouts found by walking the message definition (``mcap/fixed.py``).

A field no message carries (every array of it empty) is not in :attr:`Decoded.present`: it is
absent, not NaN. Where some messages carry it and others do not, the others read NaN.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np
from mcap_ros2._dynamic import generate_dynamic

from .errors import LogError
from .mcap.cdr import JointStateLayout, constant_words
from .mcap.fixed import fixed_layout, message_definitions
from .mcap.scan import ChannelInfo, MessageBlock, ScanResult
from .topics import JOINT_STATE_TYPE, JTC_STATE_TYPE, type_key

MAX_LAYOUTS = 16  # distinct fixed layouts tried before the general decoder takes the rest
FIELDS = ("position", "velocity", "effort")


@dataclass
class Decoded:
    """One topic's messages; rows follow the scan (not yet time-sorted), columns follow ``names``."""

    time_ns: np.ndarray  # int64 [N] log time
    stamp_ns: np.ndarray  # int64 [N] header stamp
    names: list[str]
    values: dict[str, np.ndarray]  # field -> float64 [N, J], NaN where a message lacks a value
    present: set[str]  # the fields at least one message carries
    named: np.ndarray  # bool [N, J]: the message names that joint
    origin: dict[str, str]  # field -> where in the message it came from ("position", "output.effort", ...)
    nonfinite: int
    bulk: int
    general: int
    channel: np.ndarray  # int64 [N]: the channel each row came from (a channel's rows in the order of its file)


def general_decoder(channel: ChannelInfo):
    if channel.message_encoding != "cdr" or channel.schema_encoding != "ros2msg":
        raise LogError(f"topic {channel.topic} is {channel.message_encoding}/{channel.schema_encoding}, "
                       "not ros2 CDR")
    return _decoder(channel.schema_name, channel.schema_text)


@lru_cache(maxsize=64)
def _decoder(schema_name: str, schema_text: str):
    """mcap_ros2's decoder of one schema, made once: ~0.3 ms each, and a batch reads thousands of logs."""
    return generate_dynamic(schema_name, schema_text)[schema_name]


class _Columns:
    """Joint name -> column, in order of first appearance across every message."""

    def __init__(self) -> None:
        self.names: list[str] = []
        self._col: dict[str, int] = {}

    def __call__(self, msg_names) -> list[int]:
        for n in msg_names:
            if n not in self._col:
                self._col[n] = len(self.names)
                self.names.append(n)
        return [self._col[n] for n in msg_names]


# A decoded group of messages: (row numbers, their columns, field -> [rows, cols] values, header stamps).
_Part = tuple[np.ndarray, list[int], dict[str, np.ndarray], np.ndarray]


def _joint_state_fields(msg) -> tuple[list[str], dict[str, list]]:
    return msg.name, {f: getattr(msg, f) for f in FIELDS}


def _controller_state_fields(msg) -> tuple[list[str], dict[str, list]]:
    """The set point (``reference``, or ``desired`` in the older layout) and ``output.effort``."""
    point = getattr(msg, "reference", None)
    if point is None or not (len(point.positions) or len(point.velocities)):
        point = getattr(msg, "desired", None) or point
    output = getattr(msg, "output", None)
    return msg.joint_names, {"position": point.positions if point is not None else [],
                             "velocity": point.velocities if point is not None else [],
                             "effort": output.effort if output is not None else []}


def _controller_origin(channel: ChannelInfo) -> dict[str, str]:
    """Which field of the layout a controller state's values come from (newer ``reference`` first)."""
    fields = {line.split()[1] for line in channel.schema_text.split("=" * 80)[0].splitlines()
              if len(line.split()) >= 2 and not line.lstrip().startswith("#")}
    point = "reference" if "reference" in fields else "desired"
    out = {"position": f"{point}.positions", "velocity": f"{point}.velocities"}
    if "output" in fields:
        out["effort"] = "output.effort"
    return out


@dataclass
class _Bulk:
    """A fixed layout to decode in bulk: its bytes, its dtype, and which dtype fields are our fields."""

    names: list[str]
    size: int
    template: bytes
    spans: list[tuple[int, int]]
    dtype: np.dtype
    fields: dict[str, str]  # position/velocity/effort -> dtype field
    stamp: tuple[str, str]  # dtype fields of the header stamp's sec and nanosec

    @cached_property
    def words(self) -> np.dtype:
        """The constant bytes as 8-byte words (mostly): a few compares a payload to check the layout."""
        return constant_words(self.spans, self.size)

    def fits(self, payload: bytes) -> bool:
        """One payload has this layout (its constant bytes): no need to decode it to find its layout."""
        return len(payload) == self.size and all(payload[a:b] == self.template[a:b] for a, b in self.spans)


def _joint_state_bulk(first, payload: bytes) -> _Bulk | None:
    layout = JointStateLayout.build(first.name, first.header.frame_id, len(first.position), len(first.velocity),
                                    len(first.effort))
    return _Bulk(list(layout.names), layout.size, layout.template, layout.constant_spans, layout.dtype,
                 {f: f for f in FIELDS if f in layout.dtype.names}, ("sec", "nanosec"))


def _controller_state_bulk(defs: dict, schema_name: str):
    """A controller state's fixed layout from its first payload (reference or desired, output.effort)."""
    def bulk(first, payload: bytes) -> _Bulk | None:
        fl = fixed_layout(payload, schema_name, "", defs)
        names, arrays = _controller_state_fields(first)
        if fl is None or any(len(v) not in (0, len(names)) for v in arrays.values()):
            return None
        point = "reference" if "reference.positions" in fl.arrays and (
            fl.arrays["reference.positions"][1] or fl.arrays["reference.velocities"][1]) else "desired"
        wanted = {"position": f"{point}.positions", "velocity": f"{point}.velocities", "effort": "output.effort"}
        fields = {f: a for f, a in wanted.items() if a in fl.arrays and fl.arrays[a][1]}
        stamp = ("header.stamp.sec", "header.stamp.nanosec")
        if not all(x in fl.scalars for x in stamp):
            return None
        dtype = fl.dtype(list(dict.fromkeys(fields.values())), list(stamp))
        rec = np.frombuffer(payload, dtype, count=1)
        if any(not np.array_equal(rec[a][0], np.asarray(arrays[f], np.float64)) for f, a in fields.items()):
            return None  # the walk disagrees with the general decoder: let it decode
        return _Bulk(list(names), fl.size, fl.template, fl.constant_spans(), dtype, fields, stamp)
    return bulk


def _decode_block(blk: MessageBlock, decode, fields_of, bulk_of, seen: list[_Bulk], base: int, columns: _Columns,
                  fast: bool, topic: str) -> tuple[list[_Part], int, int]:
    """One block's messages: fixed layouts in bulk (up to MAX_LAYOUTS), the rest one by one.

    ``seen`` holds the channel's layouts of earlier blocks: a payload of one of them is recognised
    from its bytes, not decoded."""
    parts: list[_Part] = []
    left = np.arange(len(blk.start))
    bulk = general = layouts = 0
    while fast and len(left) and layouts < MAX_LAYOUTS:
        payload = blk.payload(int(left[0]))
        layout = next((k for k in seen if k.fits(payload)), None)
        if layout is None:
            layout = bulk_of(decode(payload), payload)
            if layout is not None:
                seen.append(layout)
        layouts += 1
        match = _match_layout(blk, left, layout) if layout is not None else np.zeros(len(left), bool)
        if not match.any():
            break  # not a layout read in bulk (e.g. big-endian): the general decoder takes it
        rows = left[match]
        rec = _rows(blk, rows, layout.size, layout.dtype)
        values = {f: np.array(rec[name], np.float64) for f, name in layout.fields.items()}
        stamp = rec[layout.stamp[0]].astype(np.int64) * 1_000_000_000 + rec[layout.stamp[1]]
        parts.append((base + rows, columns(layout.names), values, stamp))
        bulk += len(rows)
        left = left[~match]
    for i in left:
        msg = decode(blk.payload(int(i)))
        names, arrays = fields_of(msg)
        values = {f: np.asarray(v, np.float64)[None] for f, v in arrays.items() if len(v)}
        for f, v in values.items():
            if v.shape[1] != len(names):
                raise LogError(f"a message on {topic} has {len(names)} joint names but "
                               f"{v.shape[1]} {f} values")
        stamp = np.array([msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec], np.int64)
        parts.append((np.array([base + i]), columns(names), values, stamp))
        general += 1
    return parts, bulk, general


def _assemble(parts: list[_Part], total: int, J: int):
    """The parts as [total, J] arrays per field (NaN where a message lacks a value), stamps, which joint
    each message names, the fields present and the non-finite count."""
    nonfinite = 0
    full = list(range(J))
    present = set().union(*(p[2] for p in parts)) if parts else set()
    if parts and all(p[1] == full and set(p[2]) == present for p in parts) and np.array_equal(
            np.concatenate([p[0] for p in parts]), np.arange(total)):
        # One layout for the whole topic, blocks in row order: concatenate, no re-assembly.
        values = {f: np.concatenate([p[2][f] for p in parts]) if f in present else np.full((total, J), np.nan)
                  for f in FIELDS}
        for f in present:
            bad = ~np.isfinite(values[f])
            if bad.any():
                nonfinite += int(bad.sum())
                values[f][bad] = np.nan
        return values, np.concatenate([p[3] for p in parts]), np.ones((total, J), bool), present, nonfinite
    values = {f: np.full((total, J), np.nan) for f in FIELDS}
    stamp_ns = np.zeros(total, np.int64)
    named = np.zeros((total, J), bool)
    for rows, cols, vals, stamp in parts:
        stamp_ns[rows] = stamp
        cols = np.asarray(cols, np.intp)  # a message naming no joint (a driver's first) has none
        named[rows[:, None], cols[None, :]] = True
        for f, v in vals.items():
            bad = ~np.isfinite(v)
            nonfinite += int(bad.sum())
            values[f][rows[:, None], cols[None, :]] = np.where(bad, np.nan, v)
    return values, stamp_ns, named, present, nonfinite


def decode_topic(channels: list[ChannelInfo], scan: ScanResult, fast: bool = True) -> Decoded:
    """All messages of ``channels`` (one topic, one joint type) into row-aligned arrays (rows in scan order)."""
    joint_state = type_key(channels[0].schema_name) == type_key(JOINT_STATE_TYPE)
    fields_of = _joint_state_fields if joint_state else _controller_state_fields
    decoders = {c.id: general_decoder(c) for c in channels}
    bulks = {c.id: _joint_state_bulk if joint_state else
             _controller_state_bulk(message_definitions(c.schema_name, c.schema_text), c.schema_name)
             for c in channels}
    blocks = [(b, decoders[c.id], bulks[c.id], c.id) for c in channels for b in scan.blocks.get(c.id, [])]
    total = sum(len(b[0].start) for b in blocks)
    time_ns = np.concatenate([b[0].log_time for b in blocks]) if blocks else np.zeros(0, np.int64)
    channel = np.concatenate([np.full(len(b[0].start), b[3], np.int64) for b in blocks]) if blocks else \
        np.zeros(0, np.int64)
    base = np.cumsum([0] + [len(b[0].start) for b in blocks])
    seen: dict[int, list[_Bulk]] = {c.id: [] for c in channels}
    columns = _Columns()
    parts: list[_Part] = []
    bulk = general = 0
    for bi, (blk, decode, bulk_of, cid) in enumerate(blocks):
        p, nb, ng = _decode_block(blk, decode, fields_of, bulk_of, seen[cid], int(base[bi]), columns, fast,
                                  channels[0].topic)
        parts += p
        bulk, general = bulk + nb, general + ng
    values, stamp_ns, named, present, nonfinite = _assemble(parts, total, len(columns.names))
    origin = {f: f for f in FIELDS} if joint_state else _controller_origin(channels[0])
    return Decoded(time_ns, stamp_ns, columns.names, values, present, named,
                   {f: o for f, o in origin.items() if f in present}, nonfinite, bulk, general, channel)


def is_joint_type(schema_name: str) -> bool:
    """JointState or a JTC controller state: the two kinds of joint data the reader maps."""
    return type_key(schema_name) in (type_key(JOINT_STATE_TYPE), type_key(JTC_STATE_TYPE))


def _match_layout(blk: MessageBlock, rows: np.ndarray, layout: _Bulk) -> np.ndarray:
    """Which ``rows`` of the block have exactly this layout's constant bytes (compared as words)."""
    ok = blk.size[rows] == layout.size
    idx = rows[ok]
    if not len(idx):
        return ok
    words = _rows(blk, idx, layout.size, layout.words)
    template = np.frombuffer(layout.template, layout.words)[0]
    same = np.ones(len(idx), bool)
    for name in layout.words.names:
        same &= words[name] == template[name]
    ok[np.flatnonzero(ok)[~same]] = False
    return ok


def _byte_rows(blk: MessageBlock, rows: np.ndarray, size: int) -> np.ndarray:
    """[n, size] bytes of the given payloads: a strided view when evenly spaced, else a gather."""
    starts = blk.start[rows]
    if len(starts) > 1:
        step = np.diff(starts)
        if step[0] > 0 and np.all(step == step[0]):
            return np.lib.stride_tricks.as_strided(blk.buf[starts[0]:], shape=(len(starts), size),
                                                   strides=(int(step[0]), 1), writeable=False)
    return np.lib.stride_tricks.sliding_window_view(blk.buf, size)[starts]  # gathers rows, no index array


def _rows(blk: MessageBlock, rows: np.ndarray, size: int, dtype: np.dtype) -> np.ndarray:
    """The ``size``-byte payloads as records of ``dtype``: a strided view when evenly spaced, else a copy."""
    starts = blk.start[rows]
    if len(starts) > 1:
        step = np.diff(starts)
        if step[0] >= size and np.all(step == step[0]):
            return np.ndarray(shape=(len(starts),), dtype=dtype, buffer=blk.buf,
                              offset=int(starts[0]), strides=(int(step[0]),))
    return np.ascontiguousarray(_byte_rows(blk, rows, size)).view(dtype).reshape(-1)
