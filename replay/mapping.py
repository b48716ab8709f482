"""What to read from a log: the reader's options (one place), and which topics are each arm and its reference.

An *arm* is one ``sensor_msgs/msg/JointState`` topic (``joint_topic``): what its sensors read
and the effort its actuators deliver. Its *reference* (``reference_topic``) is a JointState
(positions = the reference, velocities = the reference velocity, efforts = the commanded
torque when present: a leader arm, Franka's ``desired_joint_states``, jointdiag's
``/joint_command``) or a ``control_msgs/msg/JointTrajectoryControllerState`` (the set point,
``reference`` or the older ``desired``, and ``output.effort`` when it exists).

Rules:
- ``joint_topic="auto"``: the log's only JointState topic, or its only one named ``joint_states``
  (topics named like references, ``joint_command`` and ``desired_joint_states``, are not
  candidates); several candidates are an :class:`~replay.errors.AmbiguousTopicError` listing them.
- ``joint_topic`` given: topics or globs (comma-separated or a list), each matching topic one
  arm, in the order given (a glob's matches sorted). In a glob ``*`` matches within one level of
  the name (not ``/``), ``?`` one character.
- ``reference_topic="auto"``: the conventional partner of the arm's topic (``.../joint_command``
  beside ``.../joint_states``, ``...desired_joint_states`` beside ``...measured_joint_states``),
  or, for a single arm, the log's only controller state; else none. ``None``: none.
- ``reference_topic`` given: one per arm in the same order, or one for all, or a glob whose
  ``*`` are filled with what the arm's glob matched (``/robot/*_lead/joint_states`` pairs with
  ``--joint-topic '/robot/*_follow/joint_states'``).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace

from .errors import AmbiguousTopicError, ConfigError, MissingTopicError, TopicTypeError
from .topics import GROUND_TRUTH_TOPIC, JOINT_STATE_TYPE, JTC_STATE_TYPE, type_key

AUTO = "auto"
REFERENCE_NAMES = ("joint_command", "desired_joint_states")  # last name parts of conventional reference topics
PARTNERS = (("joint_states", "joint_command"), ("measured_joint_states", "desired_joint_states"))
_WILDCARD = re.compile(r"[*?]")
SUGGESTED = " (jointdiag inspect LOG suggests the flags)"  # said by every verb but inspect, which suggests them
_GRIPPER = re.compile(r"grip|finger|hand|claw", re.I)


def is_gripper(joint: str) -> bool:
    """A gripper's joint by its name (``gripper``, ``finger_joint1``): no arm joint."""
    return bool(_GRIPPER.search(joint))


@dataclass(frozen=True)
class ReadOptions:
    """The reader's options; every function that reads logs takes them as keyword arguments."""

    joint_topic: str | tuple[str, ...] = AUTO  # topics or globs, one arm each; "auto": detect
    reference_topic: str | tuple[str, ...] | None = AUTO  # JointState or JTC state; None: no reference
    ground_truth_topic: str | None = GROUND_TRUTH_TOPIC  # DiagnosticArray; None: skip
    joints: tuple[str, ...] | None = None  # keep and order these joints (each arm: those it has)
    start_s: float | None = None  # keep samples in [start, end) seconds after the first
    end_s: float | None = None
    time_source: str = "log"  # "log" (record log time) or "header" (message header stamps)
    fast: bool = True  # False forces the general decoder


OPTION_NAMES = tuple(f.name for f in fields(ReadOptions))


def _topic_list(value) -> str | tuple[str, ...] | None:
    """None, "auto", or a tuple of topics/globs from a string with commas or a list of them."""
    if value is None or value == AUTO:
        return value
    items = [value] if isinstance(value, str) else list(value)
    out = tuple(t.strip() for item in items for t in str(item).split(",") if t.strip())
    if not out:
        raise ConfigError(f"no topic given in {value!r}")
    return out


def read_options(**options) -> ReadOptions:
    """The options as given to a reader, checked; ``command_topic`` is the old name of ``reference_topic``."""
    if "command_topic" in options:
        command = options.pop("command_topic")
        if "reference_topic" in options and options["reference_topic"] != command:
            raise ConfigError("give the reference topic once (command_topic is another name for reference_topic)")
        options["reference_topic"] = command
    unknown = sorted(set(options) - set(OPTION_NAMES))
    if unknown:
        raise TypeError(f"unknown read option(s): {', '.join(unknown)} (known: {', '.join(OPTION_NAMES)})")
    opts = ReadOptions(**options)
    if opts.time_source not in ("log", "header"):
        raise TypeError(f"time_source must be 'log' or 'header', not {opts.time_source!r}")
    joints = opts.joints
    if isinstance(joints, str):
        joints = [j for j in joints.split(",") if j.strip()]
    return replace(opts, joint_topic=_topic_list(opts.joint_topic) or AUTO,
                   reference_topic=_topic_list(opts.reference_topic),
                   joints=None if joints is None else tuple(j.strip() for j in joints))


@dataclass(frozen=True)
class ArmTopics:
    """One arm to read: its JointState topic and where its reference comes from (None: none)."""

    joint_topic: str
    reference_topic: str | None
    reference_auto: bool = False  # picked by convention, not asked for: dropped if it does not fit


def is_joint_state(schema_name: str) -> bool:
    return type_key(schema_name) == type_key(JOINT_STATE_TYPE)


def is_controller_state(schema_name: str) -> bool:
    return type_key(schema_name) == type_key(JTC_STATE_TYPE)


def arm_name(topic: str) -> str:
    """A short name of an arm for display and entity paths: ``/robot/arm_left_follow/joint_states`` ->
    ``robot/arm_left_follow``."""
    name = topic.strip("/")
    for suffix in ("/joint_states", "_joint_states"):
        if name.endswith(suffix) and len(name) > len(suffix):
            return name[:-len(suffix)]
    return name or topic


def _last(topic: str) -> str:
    return topic.rsplit("/", 1)[-1]


def is_reference_name(topic: str) -> bool:
    """A topic named as references are (``.../joint_command``, ``.../desired_joint_states``): never an arm."""
    return _last(topic) in REFERENCE_NAMES


def _glob(pattern: str) -> re.Pattern:
    """A topic glob as a regex with one group per wildcard."""
    parts = re.split(r"([*?])", pattern)
    return re.compile("".join("([^/]*)" if p == "*" else "([^/])" if p == "?" else re.escape(p) for p in parts))


def _listing(types: dict[str, str], test=is_joint_state) -> str:
    shown = [t for t in sorted(types) if test(types[t])]
    return ", ".join(shown) or "none"


def _all_topics(types: dict[str, str]) -> str:
    return ", ".join(f"{t} ({typ})" for t, typ in sorted(types.items())) or "none"


def joint_topics(types: dict[str, str], counts: dict[str, int], spec, path=None) -> list[tuple[str, tuple]]:
    """The arms' JointState topics with the wildcard matches that picked each (empty for a literal)."""
    if spec == AUTO:
        return [(_detect_joint_topic(types, counts, path), ())]
    out: dict[str, tuple] = {}
    for pattern in spec:
        if not _WILDCARD.search(pattern):
            _check_topic(pattern, types, counts, is_joint_state, "sensor_msgs/msg/JointState", path)
            out.setdefault(pattern, ())
            continue
        rx = _glob(pattern)
        matches = {t: m.groups() for t in sorted(types) for m in [rx.fullmatch(t)] if m}
        joint = {t: g for t, g in matches.items() if is_joint_state(types[t]) and counts.get(t, 0)}
        if not joint:
            if matches:
                raise TopicTypeError(f"--joint-topic {pattern} matches {', '.join(matches)}, none a "
                                     f"sensor_msgs/msg/JointState topic with messages; the log's JointState "
                                     f"topics: {_listing(types)}", path)
            raise MissingTopicError(f"--joint-topic {pattern} matches no topic; the log's JointState topics: "
                                    f"{_listing(types)}", path)
        for t, g in joint.items():
            out.setdefault(t, g)
    return list(out.items())


def _detect_joint_topic(types: dict[str, str], counts: dict[str, int], path) -> str:
    candidates = [t for t in sorted(types) if is_joint_state(types[t]) and counts.get(t, 0)
                  and not is_reference_name(t)]
    if len(candidates) == 1:
        return candidates[0]
    named = [t for t in candidates if _last(t) == "joint_states"]
    if len(named) == 1:
        return named[0]
    if not candidates:
        raise MissingTopicError(f"no sensor_msgs/msg/JointState topic with messages to diagnose; the log's "
                                f"topics: {_all_topics(types)}", path)
    raise AmbiguousTopicError(f"{len(candidates)} JointState topics and no --joint-topic to choose: "
                              f"{', '.join(candidates)}; name the arm(s) with --joint-topic{SUGGESTED}", path)


def _check_topic(topic: str, types, counts, test, wanted: str, path) -> None:
    if topic not in types or not counts.get(topic, 0):
        raise MissingTopicError(f"no messages on {topic}; the log's topics: {_all_topics(types)}", path)
    if not test(types[topic]):
        raise TopicTypeError(f"topic {topic} has type {types[topic]}, not {wanted}", path)


def _is_reference_type(schema_name: str) -> bool:
    return is_joint_state(schema_name) or is_controller_state(schema_name)


REFERENCE_TYPES = "sensor_msgs/msg/JointState or control_msgs/msg/JointTrajectoryControllerState"


def map_arms(types: dict[str, str], counts: dict[str, int], opts: ReadOptions, path=None) -> list[ArmTopics]:
    """Each arm's topics as the options ask (see the module docstring)."""
    arms = joint_topics(types, counts, opts.joint_topic, path)
    spec = opts.reference_topic
    if spec is None:
        return [ArmTopics(t, None) for t, _ in arms]
    if spec == AUTO:
        return [ArmTopics(t, ref, True) if (ref := _conventional_reference(t, types, counts, len(arms))) else
                ArmTopics(t, None) for t, _ in arms]
    if len(spec) == len(arms) and not any(_WILDCARD.search(s) for s in spec):
        refs = list(spec)
    elif len(spec) == 1 and _WILDCARD.search(spec[0]):
        refs = [_fill(spec[0], groups, topic, path) for topic, groups in arms]
    elif len(spec) == 1:
        refs = [spec[0]] * len(arms)
    else:
        raise ConfigError(f"{len(spec)} reference topics for {len(arms)} arms ({', '.join(t for t, _ in arms)}): "
                          "give one per arm in the same order, one for all, or a glob", path)
    for ref in dict.fromkeys(refs):
        _check_topic(ref, types, counts, _is_reference_type, REFERENCE_TYPES, path)
    return [ArmTopics(t, ref) for (t, _), ref in zip(arms, refs)]


def _fill(pattern: str, groups: Sequence[str], topic: str, path) -> str:
    """The reference glob with its wildcards replaced by what the arm's glob matched."""
    holes = _WILDCARD.findall(pattern)
    if len(holes) != len(groups):
        raise ConfigError(f"--reference-topic {pattern} has {len(holes)} wildcard(s) but the arm {topic} was "
                          f"matched by {len(groups)}: a reference glob is filled from the --joint-topic glob", path)
    it = iter(groups)
    return _WILDCARD.sub(lambda _m: next(it), pattern)


def _conventional_reference(topic: str, types, counts, n_arms: int) -> str | None:
    """A reference topic named by convention for this arm, or the only controller state of a one-arm log."""
    ok = {t for t, typ in types.items() if counts.get(t, 0) and _is_reference_type(typ)}
    for mine, theirs in PARTNERS:
        if topic.endswith(mine) and (partner := topic[:-len(mine)] + theirs) in ok:
            return partner
    controllers = sorted(t for t in ok if is_controller_state(types[t]))
    return controllers[0] if n_arms == 1 and len(controllers) == 1 else None
