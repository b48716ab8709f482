"""``read_arm_logs`` / ``read_joint_log``: a joint log (ours or a robot's ROS 2 bag) as time-aligned arrays.

One :class:`JointLog` per arm: the arm's JointState topic, with its reference and command
moved onto the arm's times (which topics: ``replay/mapping.py``; decoding: ``replay/decode.py``).

Rules for what real robots write:
- rows are messages in log-time order (``time_source="header"`` uses the header stamps);
- a signal no message carries is absent: ``None``, and not in :attr:`JointLog.signals` (a
  leader arm without efforts gives a reference and reference velocity but no command);
- a joint a message does not carry, and an empty array in some messages, read as NaN there;
- a joint set may differ per message (order, subsets), but every kept joint must be named
  from the first to the last second of its topic: a joint set that changes mid-log (a joint
  that appears or disappears for good) is a :class:`~replay.errors.ChangingJointsError`;
- NaN and infinite samples are counted (``nonfinite``), stored as NaN and treated as
  missing: resampling interpolates across them like any short hole and reports long ones
  as gaps. A reference is moved onto the arm's times without bridging its own holes.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from .decode import Decoded, decode_topic, general_decoder, is_joint_type
from .errors import AmbiguousTopicError, ChangingJointsError, CorruptLogError, LogError, LogWarning, MissingJointError
from .faults import NO_TRUTH, NORMAL_CLASS, OTHER_FAULT, class_of
from .mapping import ArmTopics, ReadOptions, arm_name, map_arms, read_options
from .mcap.scan import ChannelInfo, ScanResult, scan_mcap
from .timing import GAP_PERIODS, median_rate, onto
from .topics import JOINT_STATES_TOPIC, RUN_METADATA

SIGNALS = ("position", "velocity", "effort", "reference", "reference_velocity", "command")
JOINT_SET_SLACK_S = 1.0  # a kept joint must be named within this long of its topic's first and last message
# Messages a little out of order (written as they arrived from several threads) are sorted; a step back longer than
# this is a clock set back, whose two spans no sorting makes one signal.
CLOCK_BACK_S = 0.5
MISSING_WARN_SHARE = 0.1  # of a joint's messages without a velocity or an effort where they carry its position


class TruncatedLogWarning(LogWarning):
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
    velocity: np.ndarray | None  # None when the topic carries none
    effort: np.ndarray | None
    header_stamp_ns: np.ndarray  # int64 [N]
    reference: np.ndarray | None = None  # from the reference topic, on time_ns; None without one
    reference_velocity: np.ndarray | None = None
    command: np.ndarray | None = None  # the commanded torque: the reference's efforts, a JTC's output.effort
    topic: str = JOINT_STATES_TOPIC  # the arm's JointState topic
    reference_topic: str | None = None  # where reference, reference velocity and command come from
    sources: dict[str, str] = field(default_factory=dict)  # signal -> "topic field" it was read from
    ground_truth: list[GroundTruthEvent] = field(default_factory=list)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    topics: dict[str, tuple[str, int]] = field(default_factory=dict)
    nonfinite: int = 0
    decoded_bulk: int = 0
    decoded_general: int = 0
    warnings: list[str] = field(default_factory=list)
    reference_unused: str | None = None  # why the conventional reference topic was not used (it lacks a joint)
    reference_joints: tuple[str, ...] = ()  # then the joints it names, which --joint-names reads it with
    time_source: str = "log"  # the times read: the record's log time, or the messages' header stamps

    def __len__(self) -> int:
        return len(self.time_ns)

    @property
    def signals(self) -> tuple[str, ...]:
        """The signals this log has (of :data:`SIGNALS`); the others are None."""
        return tuple(s for s in SIGNALS if getattr(self, s) is not None)

    @property
    def arm(self) -> str:
        """The arm's short name, from its topic (``/robot/arm_left_follow/joint_states`` -> ``robot/arm_left_follow``)."""
        return arm_name(self.topic)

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
        return median_rate(self.time_ns)

    def truth_changes(self) -> dict[str, list[tuple[int, int]]]:
        """joint -> [(time_ns, class index)] of its ground-truth states in time order; a state that is none of the
        ten (a custom fault) is ``OTHER_FAULT`` (it was skipped, and the joint read as normal after its onset)."""
        out: dict[str, list[tuple[int, int]]] = {}
        for e in sorted(self.ground_truth, key=lambda e: e.time_ns):  # stable: same-time events keep their order
            out.setdefault(e.joint, []).append((e.time_ns, e.class_index if e.class_index >= 0 else OTHER_FAULT))
        return out

    def labels(self, time_ns: np.ndarray | None = None) -> np.ndarray:
        """Ground-truth class index (0..9) per joint at ``time_ns`` [N, J]; ``OTHER_FAULT`` (-2) in a fault outside
        the ten; -1 where unknown."""
        t = self.time_ns if time_ns is None else np.asarray(time_ns)
        out = np.full((len(t), len(self.names)), NO_TRUTH, np.int64)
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


def _bag_files(path: Path) -> list[Path]:
    """The .mcap files of a rosbag2 folder (from its metadata.yaml), or the file itself."""
    if not path.is_dir():
        return [path]
    meta = path / "metadata.yaml"
    if meta.exists():
        try:
            info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
            files = [path / p for p in info.get("relative_file_paths", [])]
        except (yaml.YAMLError, KeyError, TypeError) as err:
            raise LogError(f"metadata.yaml is not a rosbag2 description ({err})", path) from None
        if info.get("storage_identifier", "mcap") != "mcap":
            raise LogError(f"bag storage is {info.get('storage_identifier')!r}; only mcap is read: convert it "
                           "(ros2 bag convert -i BAG -o out.yaml, out.yaml naming storage_id: mcap)", path)
    else:
        files = sorted(path.glob("*.mcap"))
    if not files:
        raise LogError("folder holds no .mcap file", path)
    return files


def read_arm_logs(path: str | Path, **options) -> list[JointLog]:
    """Read every arm of a log (an ``.mcap`` file or a rosbag2 folder): one :class:`JointLog` per arm.

    Options (:class:`~replay.mapping.ReadOptions`): ``joint_topic`` (topics or globs, one arm each;
    ``"auto"``), ``reference_topic`` (a JointState or JTC controller state per arm; ``"auto"``; None:
    none; ``command_topic`` is its old name), ``ground_truth_topic`` (None to skip); ``joints``
    keeps and orders those joints; ``start_s``/``end_s`` keep samples in [start, end) seconds
    after the first one; ``time_source`` is ``"log"`` (record log time) or ``"header"`` (header
    stamps); ``fast=False`` forces the general decoder. Raises a
    :class:`~replay.errors.LogError` subclass naming the file and the problem.
    """
    opts = read_options(**options)
    try:
        return read_scanned(Scanned.of(Path(path), opts), opts)
    except LogError:
        raise
    except Exception as err:  # a damaged file can break any decoder: report it, never crash
        raise CorruptLogError(f"cannot decode the log ({type(err).__name__}: {err})", path) from None


def read_joint_log(path: str | Path, **options) -> JointLog:
    """Read the one arm of a log (see :func:`read_arm_logs` for the options); a log whose options
    map to several arms is an :class:`~replay.errors.AmbiguousTopicError`."""
    logs = read_arm_logs(path, **options)
    if len(logs) > 1:
        raise AmbiguousTopicError(f"{len(logs)} arms ({', '.join(lg.topic for lg in logs)}); read_arm_logs "
                                  "reads each, or choose one with joint_topic", path)
    return logs[0]


def scan_log(path: Path, ground_truth_topic: str | None = None) -> tuple[list[ScanResult], list[str]]:
    """Scan every file of the log, collecting joint data (and the ground truth); a cut-off file is read
    to its last complete chunk, with a warning."""
    def wanted(c: ChannelInfo) -> bool:
        return is_joint_type(c.schema_name) or c.topic == ground_truth_topic

    scans = [scan_mcap(p, wanted) for p in _bag_files(path)]
    notes = []
    for s in scans:
        if s.truncated and (s.chunks or len(scans) > 1):  # (one file and nothing read: read_scanned's error alone)
            msg = (f"{s.path}: the recording is cut off; read {s.chunks} complete chunk(s), "
                   f"{s.recovered_bytes:,} of {s.file_bytes:,} bytes ({100 * s.recovered_bytes / max(1, s.file_bytes):.0f} %)")
            warnings.warn(msg, TruncatedLogWarning, stacklevel=4)
            notes.append(msg)
        notes += [f"{s.path}: {m}" for m in s.summary_mismatches()]
    return scans, notes


def topic_counts(scans: list[ScanResult]) -> dict[str, tuple[str, int]]:
    """topic -> (type, message count) over every file of the log: every topic, its true count."""
    topics: dict[str, tuple[str, int]] = {}
    for s in scans:
        for t, (typ, n) in s.topics().items():
            topics[t] = (typ, topics.get(t, (typ, 0))[1] + n)
    return topics


def decode_log_topic(scans: list[ScanResult], topic: str, path: Path, fast: bool = True) -> Decoded | None:
    """The messages of ``topic`` across every file, or None when no file has the topic."""
    merged = ScanResult(path)
    chans = []
    for s in scans:
        for c in s.channels_on(topic):
            key = len(merged.channels) + 1
            merged.channels[key] = c
            merged.blocks[key] = s.blocks.get(c.id, [])
            chans.append(ChannelInfo(key, c.topic, c.message_encoding, c.schema_name, c.schema_encoding,
                                     c.schema_text))
    if not chans:
        return None
    kinds = {c.schema_name for c in chans}
    if len(kinds) > 1 or not is_joint_type(chans[0].schema_name):
        raise LogError(f"topic {topic} has type(s) {', '.join(sorted(kinds))}, not joint data", path)
    return decode_topic(chans, merged, fast)


@dataclass
class Scanned:
    """A log scanned once: its files' scans, notes, every topic's type and count, and topics decoded on demand."""

    path: Path
    scans: list[ScanResult]
    notes: list[str]
    topics: dict[str, tuple[str, int]]
    fast: bool = True
    _decoded: dict[str, Decoded | None] = field(default_factory=dict)

    @classmethod
    def of(cls, path: Path, opts: ReadOptions) -> "Scanned":
        if not path.exists():
            raise LogError("no such file or folder", path)
        scans, notes = scan_log(path, opts.ground_truth_topic)
        return cls(path, scans, notes, topic_counts(scans), opts.fast)

    def decoded(self, topic: str) -> Decoded | None:
        if topic not in self._decoded:
            self._decoded[topic] = decode_log_topic(self.scans, topic, self.path, self.fast)
        return self._decoded[topic]


def _time_order(time_ns: np.ndarray, channel: np.ndarray, which: str, path: Path) -> np.ndarray | slice:
    """The messages' order in time; refused where a time steps back more than ``CLOCK_BACK_S`` from one message
    of a channel to its next (``which``: the topic's log times or header stamps), as a clock set back does: sorted,
    the samples of the two spans would interleave into one signal that no robot made."""
    step = np.diff(time_ns)
    if np.all(step >= 0):  # already in time order (the usual case): no copies
        return slice(None)
    step[channel[1:] != channel[:-1]] = 0  # another channel's rows follow a channel's, in its own time
    back = int(np.argmin(step))
    if -step[back] > CLOCK_BACK_S * 1e9:
        raise LogError(f"the {which} go back {-step[back] / 1e9:.2f} s at {(time_ns[back] - time_ns[0]) / 1e9:.2f} s "
                       "into the log (a clock set back?): its samples before and after would interleave; read the "
                       "other time (--time-source log|header) or cut the log there", path)
    return np.argsort(time_ns, kind="stable")


def _time_range(time_ns: np.ndarray, start_s: float | None, end_s: float | None):
    """Rows in [start, end) seconds after the first sample (all of them without bounds)."""
    if start_s is None and end_s is None:
        return slice(None)
    lo = time_ns[0] + int(round((start_s or 0.0) * 1e9))
    return (time_ns >= lo) & (time_ns < time_ns[0] + int(round(end_s * 1e9)) if end_s is not None else True)


def read_scanned(scanned: "Scanned", opts: ReadOptions) -> list[JointLog]:
    """The arms of a scanned log, as the options map them."""
    path, scans, notes = scanned.path, scanned.scans, scanned.notes
    topics = scanned.topics
    types = {t: typ for t, (typ, _n) in topics.items()}
    counts = {t: n for t, (_typ, n) in topics.items()}
    collected = {c.topic for s in scans for c in s.channels.values() if s.blocks.get(c.id)}
    if any(s.truncated for s in scans) and not collected:
        raise LogError("the recording is cut off before its first complete chunk: nothing to recover", path)
    arms = map_arms(types, counts, opts, path)
    decoded_topic = scanned.decoded

    metadata = {k: v for s in scans for k, v in s.metadata.items()}
    truth = _ground_truth(scans, opts.ground_truth_topic) if opts.ground_truth_topic else []
    logs = []
    for arm in arms:
        log = _arm_log(path, arm, decoded_topic(arm.joint_topic), opts, len(arms) > 1)
        log.metadata, log.topics, log.warnings = metadata, topics, list(notes)
        if arm.reference_topic:
            _attach_reference(log, decoded_topic(arm.reference_topic), arm, opts.time_source)
        log.ground_truth = _arm_truth(truth, log.arm, len(arms) > 1)
        logs.append(log)
    if opts.joints and len(arms) > 1:
        kept = {n for lg in logs for n in lg.names}
        missing = [j for j in opts.joints if j not in kept]
        if missing:
            raise MissingJointError(f"joint {missing[0]!r} is in none of the arms "
                                    f"({', '.join(lg.topic for lg in logs)})", path)
    return logs


def _arm_log(path: Path, arm: ArmTopics, js: Decoded, opts: ReadOptions, several: bool) -> JointLog:
    """One arm's JointState topic as a JointLog: time-ordered, joints chosen, time range kept."""
    topic = arm.joint_topic
    if not len(js.time_ns):
        raise LogError(f"no messages on {topic} could be read", path)
    if "position" not in js.present:
        raise LogError(f"topic {topic} carries no positions (every position array is empty)", path)
    t = js.stamp_ns if opts.time_source == "header" else js.time_ns
    order = _time_order(t, js.channel, f"{'header stamps' if opts.time_source == 'header' else 'log times'} of {topic}",
                        path)
    time_ns = t[order]
    names = js.names
    cols = list(range(len(names)))
    if opts.joints is not None:
        missing = [j for j in opts.joints if j not in names]
        if missing and not several:
            raise MissingJointError(f"joint {missing[0]!r} is not in the log (it has: {', '.join(names)})", path)
        cols = [names.index(j) for j in opts.joints if j in names]
        if not cols:
            raise MissingJointError(f"{topic} has none of the joints {', '.join(opts.joints)} "
                                    f"(it has: {', '.join(names)})", path)
    keep = _time_range(time_ns, opts.start_s, opts.end_s)
    time_ns = time_ns[keep]
    named = js.named[order][keep][:, cols]
    _check_joint_set(time_ns, named, [names[c] for c in cols], topic, path)

    def signal(f: str) -> np.ndarray | None:
        return js.values[f][order][keep][:, cols] if f in js.present else None

    log = JointLog(path=path, time_ns=time_ns, names=[names[c] for c in cols], position=signal("position"),
                   velocity=signal("velocity"), effort=signal("effort"), header_stamp_ns=js.stamp_ns[order][keep],
                   topic=topic, nonfinite=js.nonfinite, decoded_bulk=js.bulk, decoded_general=js.general,
                   time_source=opts.time_source)
    log.sources = {f: f"{topic} {js.origin[f]}" for f in ("position", "velocity", "effort") if f in js.present}
    _warn_of_missing(log)
    return log


def _warn_of_missing(log: JointLog) -> None:
    """Warn where a joint's velocity or effort is missing, in holes of at most ``GAP_PERIODS`` messages, from more
    than ``MISSING_WARN_SHARE`` of the messages that carry its position (empty arrays in some messages): resampling
    interpolates over such short holes, and the diagnosis reads the interpolation (a normal log whose effort was
    empty in every other message read unknown). Longer holes are gaps, reported as such."""
    read = np.isfinite(log.position)
    for signal in ("velocity", "effort"):
        values = getattr(log, signal)
        if values is None:
            continue
        share = np.array([_in_short_holes(~np.isfinite(values[read[:, j], j])) for j in range(len(log.names))])
        j = int(np.argmax(share))
        if share[j] > MISSING_WARN_SHARE:
            msg = (f"{log.path}: its {signal} of {log.names[j]} is missing from {100 * share[j]:.0f} % of the messages "
                   f"of {log.topic} that carry its position, in short holes: interpolated over, which the diagnosis "
                   "reads")
            warnings.warn(msg, LogWarning, stacklevel=5)
            log.warnings.append(msg)


def _in_short_holes(missing: np.ndarray) -> float:
    """The share of samples [N] in runs of ``missing`` at most ``GAP_PERIODS`` long."""
    edges = np.diff(np.concatenate([[0], missing.astype(np.int8), [0]]))
    lengths = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)
    return float(lengths[lengths <= GAP_PERIODS].sum() / max(len(missing), 1))


def joint_spans(time_ns: np.ndarray, named: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per joint, the first and last time a message names it (int64 [J] each; -1 where never)."""
    any_ = named.any(axis=0)
    first = np.where(any_, time_ns[np.argmax(named, axis=0)], -1)
    last = np.where(any_, time_ns[len(time_ns) - 1 - np.argmax(named[::-1], axis=0)], -1)
    return first, last


def changing_joints(time_ns: np.ndarray, named: np.ndarray, names: list[str]) -> list[str]:
    """The joints not named from the first to the last second of the topic, as "name a-b s" lines."""
    if not len(time_ns) or named.all():
        return []
    first, last = joint_spans(time_ns, named)
    slack = int(JOINT_SET_SLACK_S * 1e9)
    t0, t1 = int(time_ns[0]), int(time_ns[-1])
    out = []
    for j, name in enumerate(names):
        if first[j] < 0 or first[j] > t0 + slack or last[j] < t1 - slack:
            out.append(f"{name} named only {(first[j] - t0) / 1e9:.2f}-{(last[j] - t0) / 1e9:.2f} s"
                       if first[j] >= 0 else f"{name} never named")
    return out


def _check_joint_set(time_ns: np.ndarray, named: np.ndarray, names: list[str], topic: str, path) -> None:
    bad = changing_joints(time_ns, named, names)
    if bad:
        span = (time_ns[-1] - time_ns[0]) / 1e9
        raise ChangingJointsError(f"the joint set of {topic} changes mid-log: {'; '.join(bad)} of 0.00-{span:.2f} s; "
                                  "keep the joints named throughout with --joint-names", path)


def _attach_reference(log: JointLog, ref: Decoded, arm: ArmTopics, time_source: str) -> None:
    """Reference, reference velocity and command from the reference topic, on the arm's times."""
    topic = arm.reference_topic
    missing = [n for n in log.names if n not in ref.names]
    if missing:
        common = [n for n in log.names if n in ref.names]
        hint = (f"; keep the joints both have with --joint-names {','.join(common)}" if common else
                "; its joints are other joints than the arm's")
        if arm.reference_auto:  # a convention that does not fit this log: no reference, said so
            lacks = f"{topic} does not name {', '.join(missing)} of {log.topic}"
            log.warnings.append(f"{lacks}: not used as reference")
            log.reference_unused, log.reference_joints = lacks + hint, tuple(common)
            return
        raise MissingJointError(f"the reference topic {topic} lacks joint(s) {', '.join(missing)} of the arm "
                                f"{log.topic} (it has: {', '.join(ref.names)}){hint}", log.path)
    t = ref.stamp_ns if time_source == "header" else ref.time_ns
    o = np.argsort(t, kind="stable")
    cols = [ref.names.index(n) for n in log.names]
    rt = t[o]
    # The same samples (Franka's measured and desired states, a JTC and its broadcaster in one update):
    # equal header stamps pair them exactly, whatever the log times say.
    same = (len(rt) == len(log.time_ns) and np.array_equal(rt, log.time_ns)) or (
        len(ref.stamp_ns) == len(log.header_stamp_ns) and np.array_equal(ref.stamp_ns[o], log.header_stamp_ns))
    if not same and len(rt) and len(log) and (rt[-1] < log.time_ns[0] or rt[0] > log.time_ns[-1]):
        apart = abs(int(rt[0]) - int(log.time_ns[0])) / 1e9  # (it read as a reference NaN throughout)
        other = "log" if time_source == "header" else "header"
        apart = (f"the {'header stamps' if time_source == 'header' else 'log times'} of {topic} and {log.topic} do "
                 f"not overlap (they start {apart:,.1f} s apart)")
        if arm.reference_auto:  # a convention that does not fit this log: no reference, said so
            log.warnings.append(f"{apart}: not used as reference")
            log.reference_unused = f"{apart}; read the other time (--time-source {other})"
            return
        raise LogError(f"{apart}: read the other time (--time-source {other}), or give the reference that goes "
                       "with the arm", log.path)
    log.reference_topic = topic
    for attr, f in (("reference", "position"), ("reference_velocity", "velocity"), ("command", "effort")):
        if f not in ref.present:
            continue
        v = ref.values[f][o][:, cols]
        if same:
            setattr(log, attr, v)
        elif len(rt) > 1:  # another clock: onto the arm's times, the reference's holes kept as holes
            setattr(log, attr, onto(log.time_ns, rt, v))
        else:
            continue
        log.sources[attr] = f"{topic} {ref.origin[f]}"


def _arm_truth(events: list[GroundTruthEvent], arm: str, several: bool) -> list[GroundTruthEvent]:
    """The ground truth of one arm: statuses named ``<arm>/<joint>`` for it, plain joint names for any arm."""
    out = []
    for e in events:
        if several and e.joint.startswith(arm + "/"):
            out.append(GroundTruthEvent(e.time_ns, e.joint[len(arm) + 1:], e.fault_id))
        elif "/" not in e.joint or not several:
            out.append(e)
    return out

def _ground_truth(scans: list[ScanResult], topic: str) -> list[GroundTruthEvent]:
    events = []
    for s in scans:
        for c in s.channels_on(topic):
            if not c.schema_name.replace("/msg/", "/").endswith("diagnostic_msgs/DiagnosticArray"):
                continue
            decode = general_decoder(c)
            for blk in s.blocks.get(c.id, []):
                for i in range(len(blk.start)):
                    msg = decode(blk.payload(i))
                    for st in msg.status:
                        kv = {v.key: v.value for v in st.values}
                        fault_id = kv.get("fault_id") or st.message.split(" ")[0]
                        events.append(GroundTruthEvent(int(blk.log_time[i]), st.name, fault_id))
    events.sort(key=lambda e: e.time_ns)
    return events
