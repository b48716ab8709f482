"""``read_joint_log``: a joint log (ours or a robot's ROS 2 bag) as time-aligned numpy arrays.

JointState payloads are decoded in bulk when they share a fixed layout (same joints, frame
id and array lengths: the usual case), a few layouts at a time when joints come in several
orders or subsets, and by the general ``mcap_ros2`` decoder otherwise; both paths give the
same numbers (``fast=False`` forces the general one). Each chunk is decoded as soon as the
scanner has checked it, into arrays sized from the message indexes, so its values are copied
once while the chunk is still in the cache and the decompressed log is never held whole.

Rules for what real robots write:
- rows are messages in log-time order (``time_source="header"`` uses the header stamps);
- a joint a message does not carry, and an empty velocity or effort array, read as NaN;
- NaN and infinite samples are counted (``nonfinite``), stored as NaN and treated as
  missing: resampling interpolates across them like any short hole and reports long ones
  as gaps.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mcap_ros2._dynamic import generate_dynamic

from .errors import CorruptLogError, LogError, MissingJointError, MissingTopicError
from .faults import NORMAL_CLASS, class_of
from .mcap.cdr import JointStateLayout
from .mcap.scan import ChannelInfo, MessageBlock, ScanResult, scan_mcap
from .topics import COMMAND_TOPIC, GROUND_TRUTH_TOPIC, JOINT_STATES_TOPIC, RUN_METADATA

MAX_LAYOUTS = 16  # distinct fixed layouts tried before the general decoder takes the rest
FIELDS = ("position", "velocity", "effort")


class TruncatedLogWarning(UserWarning):
    """The log was cut off; it was read up to its last complete chunk."""


@dataclass
class GroundTruthEvent:
    """From ``time_ns`` on, ``joint`` is in the state ``fault_id``."""

    time_ns: int
    joint: str
    fault_id: str  # F1..F10, or the message text when it is not one of ours

    @property
    def class_index(self) -> int:
        """0..9, or -1 when the state is not one of the ten."""
        return class_of(self.fault_id)


@dataclass
class JointLog:
    """One log as arrays; rows are samples in time order, columns follow ``names``."""

    path: Path
    time_ns: np.ndarray  # int64 [N]
    names: list[str]
    position: np.ndarray  # float64 [N, J]
    velocity: np.ndarray
    effort: np.ndarray
    header_stamp_ns: np.ndarray  # int64 [N]
    reference: np.ndarray | None = None  # from the command topic, on time_ns; None without one
    reference_velocity: np.ndarray | None = None
    command: np.ndarray | None = None
    ground_truth: list[GroundTruthEvent] = field(default_factory=list)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    topics: dict[str, tuple[str, int]] = field(default_factory=dict)
    nonfinite: int = 0
    decoded_bulk: int = 0
    decoded_general: int = 0
    warnings: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.time_ns)

    @property
    def run(self) -> dict[str, str]:
        """Our simulation metadata (empty for logs from elsewhere)."""
        return self.metadata.get(RUN_METADATA, {})

    @property
    def run_id(self) -> str:
        return self.run.get("run_id") or self.path.stem

    @property
    def time_s(self) -> np.ndarray:
        """Seconds since the first sample."""
        return (self.time_ns - self.time_ns[0]) / 1e9 if len(self) else np.zeros(0)

    @property
    def duration_s(self) -> float:
        return float(self.time_ns[-1] - self.time_ns[0]) / 1e9 if len(self) > 1 else 0.0

    @property
    def rate_hz(self) -> float:
        """Median sample rate."""
        dt = np.diff(self.time_ns)
        dt = dt[dt > 0]
        return float(1e9 / np.median(dt)) if len(dt) else 0.0

    def truth_changes(self) -> dict[str, list[tuple[int, int]]]:
        """joint -> [(time_ns, class index)] of its known ground-truth states, in time order."""
        out: dict[str, list[tuple[int, int]]] = {}
        for e in sorted(self.ground_truth, key=lambda e: e.time_ns):  # stable: same-time events keep their order
            if e.class_index >= 0:
                out.setdefault(e.joint, []).append((e.time_ns, e.class_index))
        return out

    def labels(self, time_ns: np.ndarray | None = None) -> np.ndarray:
        """Ground-truth class index (0..9) per joint at ``time_ns`` [N, J]; -1 where unknown."""
        t = self.time_ns if time_ns is None else np.asarray(time_ns)
        out = np.full((len(t), len(self.names)), -1, np.int64)
        changes = self.truth_changes()
        for j, name in enumerate(self.names):
            if name not in changes:
                continue
            times, classes = (np.array(v) for v in zip(*changes[name]))
            k = np.searchsorted(times, t, side="right") - 1
            # Before the first event the state is the first event's (a log starts with one).
            out[:, j] = classes[np.clip(k, 0, None)]
        return out

    def fault_onsets(self) -> dict[str, float]:
        """joint -> seconds from the first sample to its first known fault (not normal) state."""
        t0 = int(self.time_ns[0]) if len(self) else 0
        return {joint: max(0.0, (next(t for t, c in ch if c != NORMAL_CLASS) - t0) / 1e9)
                for joint, ch in self.truth_changes().items() if any(c != NORMAL_CLASS for _, c in ch)}


@dataclass
class _Decoded:
    time_ns: np.ndarray
    stamp_ns: np.ndarray
    names: list[str]
    values: dict[str, np.ndarray]
    nonfinite: int
    bulk: int
    general: int


def _general_decoder(channel: ChannelInfo):
    if channel.message_encoding != "cdr" or channel.schema_encoding != "ros2msg":
        raise LogError(f"topic {channel.topic} is {channel.message_encoding}/{channel.schema_encoding}, "
                       "not ros2 CDR")
    return generate_dynamic(channel.schema_name, channel.schema_text)[channel.schema_name]


def _is_joint_state(channel: ChannelInfo) -> bool:
    return channel.schema_name.replace("/msg/", "/").endswith("sensor_msgs/JointState")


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


# A decoded group of one block's messages: (their rows in the block: a slice for all of them, else row
# numbers; joint names; field -> [rows, joints] values; header stamps). Bulk values are views of the chunk.
_Part = tuple[slice | np.ndarray, list[str], dict[str, np.ndarray], np.ndarray]


def _decode_block(blk: MessageBlock, decode, known: list[JointStateLayout],
                  fast: bool) -> tuple[list[_Part], int, int]:
    """One block's messages: fixed layouts in bulk (up to MAX_LAYOUTS), the rest one by one."""
    parts: list[_Part] = []
    left = np.arange(len(blk.start))
    bulk = general = layouts = 0
    while fast and len(left) and layouts < MAX_LAYOUTS:
        layout = _layout_of(blk.payload(int(left[0])), decode, known)
        layouts += 1
        match = _match_layout(blk, left, layout)
        if not match.any():
            break  # not our CDR flavour (e.g. big-endian): the general decoder takes it
        for f, count in zip(FIELDS, (layout.n_position, layout.n_velocity, layout.n_effort)):
            if count and count != len(layout.names):
                raise LogError(f"a JointState message has {len(layout.names)} names but {count} {f} values")
        rows = left[match]
        rec = _records(blk, rows, layout.dtype)
        values = {f: rec[f] for f in FIELDS if f in rec.dtype.names}
        stamp = rec["sec"].astype(np.int64) * 1_000_000_000 + rec["nanosec"]
        parts.append((slice(0, len(rows)) if len(rows) == len(blk.start) else rows, list(layout.names), values,
                      stamp))
        bulk += len(rows)
        left = left[~match]
    for i in left:
        msg = decode(blk.payload(int(i)))
        values = {f: np.asarray(getattr(msg, f), np.float64)[None] for f in FIELDS if len(getattr(msg, f))}
        for f, v in values.items():
            if v.shape[1] != len(msg.name):
                raise LogError(f"a JointState message has {len(msg.name)} names but {v.shape[1]} {f} values")
        stamp = np.array([msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec], np.int64)
        parts.append((np.array([i]), list(msg.name), values, stamp))
        general += 1
    return parts, bulk, general


def _layout_of(payload: bytes, decode, known: list[JointStateLayout]) -> JointStateLayout:
    """The fixed layout of ``payload``: one seen before when its bytes match (the usual case, no decoding),
    else built from the decoded message. ``known`` holds the latest MAX_LAYOUTS, most recent first."""
    for k, layout in enumerate(known):
        if layout.matches_payload(payload):  # then decoding it would give this very layout
            known.insert(0, known.pop(k))
            return layout
    first = decode(payload)
    layout = JointStateLayout.build(first.name, first.header.frame_id, len(first.position),
                                    len(first.velocity), len(first.effort))
    known.insert(0, layout)
    del known[MAX_LAYOUTS:]
    return layout


class _ChannelRows:
    """One channel's JointState messages as rows, decoded block by block while the chunk is fresh in memory.

    The arrays are sized from the message indexes and grow when they are short (rows) or when a joint
    turns up later (columns); every cell a message does not carry is NaN. A decoding error is kept,
    and raised when the topic is asked for, after the whole file has been scanned (its CRC errors first).
    """

    def __init__(self, channel: ChannelInfo, fast: bool, expected: int):
        self.fast = fast
        self.decode = self.setup_error = self.error = None
        try:
            self.decode = _general_decoder(channel)
        except Exception as err:  # raised later, in its place (a damaged schema can break the parser)
            self.setup_error = err
        self.columns = _Columns()
        self.n = self.nonfinite = self.bulk = self.general = 0
        self.time_ns = np.empty(expected, np.int64)
        self.stamp_ns = np.empty(expected, np.int64)
        self.values = {f: np.empty((expected, 0)) for f in FIELDS}

    def add(self, blk: MessageBlock, known: list[JointStateLayout]) -> None:
        if self.decode is None or self.error is not None:
            return
        try:
            self._add(blk, known)
        except Exception as err:  # raised later, in its place, like any decoding error
            self.error = err

    def _add(self, blk: MessageBlock, known: list[JointStateLayout]) -> None:
        m = len(blk.start)
        self._reserve(self.n + m)
        self.time_ns[self.n:self.n + m] = blk.log_time
        parts, bulk, general = _decode_block(blk, self.decode, known, self.fast)
        for at, names, vals, stamp in parts:
            cols = self.columns(names)
            self._widen(len(self.columns.names), self.n + m)
            rows = slice(self.n + at.start, self.n + at.stop) if isinstance(at, slice) else self.n + at
            self.stamp_ns[rows] = stamp
            self._put(rows, cols, vals)
        self.n += m
        self.bulk += bulk
        self.general += general

    def _put(self, rows: slice | np.ndarray, cols: list[int], vals: dict[str, np.ndarray]) -> None:
        """Write a part's values (NaN for the fields and joints it lacks), counting non-finite ones as NaN."""
        every = cols == list(range(len(self.columns.names)))
        for f in FIELDS:
            out = self.values[f]
            if f not in vals:
                out[rows] = np.nan
            elif every and isinstance(rows, slice):  # the usual block: one copy, checked where it landed
                dst = out[rows]
                dst[...] = vals[f]
                self._count_nonfinite(dst)
            else:
                v = np.array(vals[f], np.float64)
                self._count_nonfinite(v)
                at = np.arange(rows.start, rows.stop) if isinstance(rows, slice) else rows
                if not every:
                    out[at] = np.nan
                out[at[:, None], np.asarray(cols)[None, :]] = v

    def _count_nonfinite(self, v: np.ndarray) -> None:
        bad = ~np.isfinite(v)
        if bad.any():
            self.nonfinite += int(bad.sum())
            v[bad] = np.nan

    def _reserve(self, rows: int) -> None:
        if rows > len(self.time_ns):
            cap = max(rows, 2 * len(self.time_ns))
            self.time_ns, self.stamp_ns = (self._grown(a, cap) for a in (self.time_ns, self.stamp_ns))
            self.values = {f: self._grown(v, cap) for f, v in self.values.items()}

    def _grown(self, a: np.ndarray, cap: int) -> np.ndarray:
        out = np.empty((cap, *a.shape[1:]), a.dtype)
        out[:self.n] = a[:self.n]
        return out

    def _widen(self, width: int, rows: int) -> None:
        """Room for ``width`` joints; the new ones read NaN in the first ``rows`` rows (the later ones get
        every column written)."""
        for f, v in self.values.items():
            if v.shape[1] < width:
                self.values[f] = np.empty((len(v), width))
                self.values[f][:rows, :v.shape[1]] = v[:rows]
                self.values[f][:rows, v.shape[1]:] = np.nan

    def result(self) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
        """values, log times and stamps of the rows read (trimmed: a copy only when the indexes were short)."""
        trim = (lambda a: a[:self.n]) if self.n == len(self.time_ns) else (lambda a: a[:self.n].copy())
        return {f: trim(v) for f, v in self.values.items()}, trim(self.time_ns), trim(self.stamp_ns)


class _TopicRows:
    """The JointState messages of one topic, in every file of the log, decoded as the scanner reads them."""

    def __init__(self, fast: bool):
        self.fast = fast
        self.known: list[JointStateLayout] = []  # layouts seen, shared by the topic's channels
        self.channels: dict[tuple[int, int], _ChannelRows] = {}  # (file, channel id) -> rows

    def sink(self, file: int):
        """The scanner's sink for this topic in file number ``file``."""
        def add(channel: ChannelInfo, blk: MessageBlock, expected: int) -> None:
            key = (file, channel.id)
            if key not in self.channels:
                if not _is_joint_state(channel):
                    return  # _decode_topic reports the topic's type
                self.channels[key] = _ChannelRows(channel, self.fast, expected)
            self.channels[key].add(blk, self.known)
        return add

    def decoded(self, keys: list[tuple[int, int]]) -> _Decoded:
        """The rows of these channels, in this order (the errors met while decoding them raised here)."""
        chans = [self.channels[k] for k in keys if k in self.channels]
        for err in [c.setup_error for c in chans] + [c.error for c in chans]:
            if err is not None:
                raise err
        bulk, general, nonfinite = (sum(getattr(c, a) for c in chans) for a in ("bulk", "general", "nonfinite"))
        if len(chans) == 1:  # the usual case: the channel's arrays are the topic's
            values, time_ns, stamp_ns = chans[0].result()
            return _Decoded(time_ns, stamp_ns, chans[0].columns.names, values, nonfinite, bulk, general)
        columns = _Columns()
        placed = [(c, columns(c.columns.names), c.result()) for c in chans]
        total = sum(c.n for c in chans)
        values = {f: np.full((total, len(columns.names)), np.nan) for f in FIELDS}
        row = 0
        for c, cols, (vals, _, _) in placed:
            for f in FIELDS:
                values[f][row:row + c.n, cols] = vals[f]
            row += c.n
        time_ns = np.concatenate([r[1] for _, _, r in placed]) if placed else np.zeros(0, np.int64)
        stamp_ns = np.concatenate([r[2] for _, _, r in placed]) if placed else np.zeros(0, np.int64)
        return _Decoded(time_ns, stamp_ns, columns.names, values, nonfinite, bulk, general)


def _match_layout(blk: MessageBlock, rows: np.ndarray, layout: JointStateLayout) -> np.ndarray:
    """Which ``rows`` of the block have exactly this layout's constant bytes."""
    ok = blk.size[rows] == layout.size
    idx = rows[ok]
    if len(idx):
        ok[np.flatnonzero(ok)[~layout.matches(_records(blk, idx, layout.constant_words))]] = False
    return ok


def _records(blk: MessageBlock, rows: np.ndarray, dtype: np.dtype) -> np.ndarray:
    """The payloads ``rows`` (each at least ``dtype.itemsize`` long) as records of a structured dtype.

    Evenly spaced payloads (one channel, one layout: the usual chunk) are a strided view, no copy;
    others are gathered from a view with a record at every byte.
    """
    starts = blk.start[rows]
    if len(starts) > 1:
        step = np.diff(starts)
        if step[0] >= dtype.itemsize and np.all(step == step[0]):
            return np.ndarray(shape=(len(starts),), dtype=dtype, buffer=blk.buf, offset=int(starts[0]),
                              strides=(int(step[0]),))
    every = np.ndarray(shape=(len(blk.buf) - dtype.itemsize + 1,), dtype=dtype, buffer=blk.buf, strides=(1,))
    return every[starts]


def _bag_files(path: Path) -> list[Path]:
    """The .mcap files of a rosbag2 folder (from its metadata.yaml), or the file itself."""
    if not path.is_dir():
        return [path]
    meta = path / "metadata.yaml"
    if meta.exists():
        import yaml  # only rosbag2 folders need it (~10 ms to import)

        try:
            info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
            files = [path / p for p in info.get("relative_file_paths", [])]
        except (yaml.YAMLError, KeyError, TypeError) as err:
            raise LogError(f"metadata.yaml is not a rosbag2 description ({err})", path) from None
        if info.get("storage_identifier", "mcap") != "mcap":
            raise LogError(f"bag storage is {info.get('storage_identifier')!r}; only mcap is supported", path)
    else:
        files = sorted(path.glob("*.mcap"))
    if not files:
        raise LogError("folder holds no .mcap file", path)
    return files


def read_joint_log(path: str | Path, **options) -> JointLog:
    """Read a joint log from an ``.mcap`` file or a rosbag2 folder.

    Options: ``joint_topic``, ``command_topic``, ``ground_truth_topic`` (None to skip);
    ``joints`` keeps and orders those joints; ``start_s``/``end_s`` keep samples in
    [start, end) seconds after the first one; ``time_source`` is ``"log"`` (record log time)
    or ``"header"`` (JointState header stamps); ``fast=False`` forces the general decoder.
    Raises a :class:`~replay.errors.LogError` subclass naming the file and the problem.
    """
    try:
        return _read_joint_log(Path(path), **options)
    except LogError:
        raise
    except TypeError:
        raise
    except Exception as err:  # a damaged file can break any decoder: report it, never crash
        raise CorruptLogError(f"cannot decode the log ({type(err).__name__}: {err})", path) from None


def _scan_files(path: Path, wanted: set[str], decoders: dict[str, _TopicRows]) -> tuple[list[ScanResult], list[str]]:
    """Scan every file of the log, the JointState topics decoded on the way; a cut-off one is read to its
    last complete chunk, with a warning."""
    scans = [scan_mcap(p, wanted, {t: rows.sink(k) for t, rows in decoders.items()})
             for k, p in enumerate(_bag_files(path))]
    notes = []
    for s in scans:
        if s.truncated:
            msg = (f"{s.path}: the recording is cut off; read {s.chunks} complete chunk(s), "
                   f"{s.recovered_bytes:,} of {s.file_bytes:,} bytes ({100 * s.recovered_bytes / max(1, s.file_bytes):.0f} %)")
            warnings.warn(msg, TruncatedLogWarning, stacklevel=4)
            notes.append(msg)
    return scans, notes


def _topic_counts(scans: list[ScanResult]) -> dict[str, tuple[str, int]]:
    topics: dict[str, tuple[str, int]] = {}
    for s in scans:
        for t, (typ, n) in s.topics().items():
            topics[t] = (typ, topics.get(t, (typ, 0))[1] + n)
    return topics


def _decode_topic(scans: list[ScanResult], topic: str, path: Path, rows: _TopicRows) -> _Decoded | None:
    """The JointState messages of ``topic`` across every file, or None when no file has the topic."""
    chans = [(k, c) for k, s in enumerate(scans) for c in s.channels_on(topic)]
    if not chans:
        return None
    for _, c in chans:
        if not _is_joint_state(c):
            raise LogError(f"topic {topic} has type {c.schema_name}, not sensor_msgs/msg/JointState", path)
    return rows.decoded([(k, c.id) for k, c in chans])


def _in_time_order(js: _Decoded, time_source: str) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray]:
    t_sort = js.stamp_ns if time_source == "header" else js.time_ns
    if np.all(t_sort[1:] >= t_sort[:-1]):  # already in time order (the usual case): no copies
        return t_sort, js.values, js.stamp_ns
    order = np.argsort(t_sort, kind="stable")
    return t_sort[order], {f: v[order] for f, v in js.values.items()}, js.stamp_ns[order]


def _time_range(time_ns: np.ndarray, start_s: float | None, end_s: float | None):
    """Rows in [start, end) seconds after the first sample (all of them without bounds)."""
    if start_s is None and end_s is None:
        return slice(None)
    lo = time_ns[0] + int(round((start_s or 0.0) * 1e9))
    return (time_ns >= lo) & (time_ns < time_ns[0] + int(round(end_s * 1e9)) if end_s is not None else True)


def _attach_reference(log: JointLog, cmd: _Decoded) -> None:
    """Reference, reference velocity and command from the command topic, on the joint states' times."""
    if not len(cmd.time_ns) or not all(n in cmd.names for n in log.names):
        return
    o = np.argsort(cmd.time_ns, kind="stable")
    cols = [cmd.names.index(n) for n in log.names]
    ct = cmd.time_ns[o]
    for attr, f in (("reference", "position"), ("reference_velocity", "velocity"), ("command", "effort")):
        v = cmd.values[f][o][:, cols]
        if len(ct) == len(log.time_ns) and np.array_equal(ct, log.time_ns):
            setattr(log, attr, v)
        else:  # another clock: interpolate onto the joint states' times
            setattr(log, attr, np.stack([np.interp(log.time_ns, ct, v[:, j], left=np.nan, right=np.nan)
                                         for j in range(v.shape[1])], axis=1) if len(ct) > 1 else None)


def _read_joint_log(path: Path, *, joint_topic: str = JOINT_STATES_TOPIC,
                    command_topic: str | None = COMMAND_TOPIC, ground_truth_topic: str | None = GROUND_TRUTH_TOPIC,
                    joints: list[str] | None = None, start_s: float | None = None, end_s: float | None = None,
                    time_source: str = "log", fast: bool = True) -> JointLog:
    if not path.exists():
        raise LogError("no such file or folder", path)
    if time_source not in ("log", "header"):
        raise TypeError(f"time_source must be 'log' or 'header', not {time_source!r}")
    decoders = {t: _TopicRows(fast) for t in (joint_topic, command_topic) if t}
    scans, notes = _scan_files(path, {t for t in (joint_topic, command_topic, ground_truth_topic) if t}, decoders)
    topics = _topic_counts(scans)
    js = _decode_topic(scans, joint_topic, path, decoders[joint_topic])
    if (js is None or not len(js.time_ns)) and any(s.truncated for s in scans):
        raise LogError("the recording is cut off before its first complete chunk: nothing to recover", path)
    if js is None or not len(js.time_ns):
        have = ", ".join(f"{t} ({typ})" for t, (typ, _n) in sorted(topics.items())) or "none"
        raise MissingTopicError(f"no messages on {joint_topic}; the log's topics: {have}", path)
    time_ns, values, stamp = _in_time_order(js, time_source)
    names = js.names
    if joints is not None:
        missing = [j for j in joints if j not in names]
        if missing:
            raise MissingJointError(f"joint {missing[0]!r} is not in the log (it has: {', '.join(names)})", path)
        cols = [names.index(j) for j in joints]
        values = {f: v[:, cols] for f, v in values.items()}
        names = list(joints)
    keep = _time_range(time_ns, start_s, end_s)
    log = JointLog(path=path, time_ns=time_ns[keep], names=list(names),
                   position=values["position"][keep], velocity=values["velocity"][keep],
                   effort=values["effort"][keep], header_stamp_ns=stamp[keep],
                   metadata={k: v for s in scans for k, v in s.metadata.items()}, topics=topics,
                   nonfinite=js.nonfinite, decoded_bulk=js.bulk, decoded_general=js.general, warnings=notes)
    cmd = _decode_topic(scans, command_topic, path, decoders[command_topic]) if command_topic else None
    if cmd is not None:
        _attach_reference(log, cmd)
    if ground_truth_topic:
        log.ground_truth = _ground_truth(scans, ground_truth_topic)
    return log


def _ground_truth(scans: list[ScanResult], topic: str) -> list[GroundTruthEvent]:
    events = []
    for s in scans:
        for c in s.channels_on(topic):
            if not c.schema_name.replace("/msg/", "/").endswith("diagnostic_msgs/DiagnosticArray"):
                continue
            decode = _general_decoder(c)
            for blk in s.blocks.get(c.id, []):
                for i in range(len(blk.start)):
                    msg = decode(blk.payload(i))
                    for st in msg.status:
                        kv = {v.key: v.value for v in st.values}
                        fault_id = kv.get("fault_id") or st.message.split(" ")[0]
                        events.append(GroundTruthEvent(int(blk.log_time[i]), st.name, fault_id))
    events.sort(key=lambda e: e.time_ns)
    return events
