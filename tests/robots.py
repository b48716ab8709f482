"""Logs written the way real robots write them, by independent writers (``mcap_ros2``'s and ``rosbags``').

- :func:`write_teleop_log`: arms driven by leader arms (ALOHA / LeRobot style): per side a leader
  ``/robot/arm_<side>_lead/joint_states`` and a follower ``/robot/arm_<side>_follow/joint_states``,
  6 joints and a gripper each, ~50 Hz with jitter and holes, header stamps from the robot's
  clock (acquisition) while log times are the recorder's (later), leaders without effort,
  camera-info topics beside; no ``/joint_states``, no controller command.
- :func:`write_franka_log`: ``/franka/measured_joint_states`` + ``/franka/desired_joint_states``
  (q, dq, tau_J and q_d, dq_d, tau_J_d), as franka_robot_state_broadcaster publishes them.
- :func:`write_jtc_bag`: a rosbag2 folder written by ``rosbags``: ``/joint_states`` and a
  ``control_msgs/msg/JointTrajectoryControllerState`` in the layout of one distribution
  (``old``: Foxy / Humble <= 4.3; ``humble``: 4.4+ with both sets; ``jazzy``: 5.3+).
- :func:`inject_fault`: a recorded follower's reading made faulty from a time on (frozen,
  zeroed or offset position, or bursts of noise on it), the rest of the file copied as it is; :func:`apply_reading_fault`
  does the same to arrays (the generators use it).

Every generator returns what it wrote (:class:`Topic` per JointState topic) so tests compare
values, not just shapes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mcap_ros2.writer import Writer as Ros2Writer

from replay.mcap import msgdefs

ARM_JOINTS = ("waist", "shoulder", "elbow", "forearm_roll", "wrist_angle", "wrist_rotate")
GRIPPER = "gripper"
FRANKA_JOINTS = tuple(f"fr3_joint{k}" for k in range(1, 8))
UR_JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
             "wrist_3_joint")
EPOCH_NS = 1_717_000_000 * 10**9
ROBOT_SEED = 7  # what is the robot's own (a follower's calibration offset) is the same in every log of it
CAMERA_INFO_TYPE = "sensor_msgs/msg/CameraInfo"
CAMERA_INFO = (
    "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] d\nfloat64[9] k\n"
    "float64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\nRegionOfInterest roi\n"
    f"{'=' * 80}\nMSG: sensor_msgs/RegionOfInterest\nuint32 x_offset\nuint32 y_offset\nuint32 height\n"
    f"uint32 width\nbool do_rectify\n{'=' * 80}\nMSG: std_msgs/Header\n{msgdefs.HEADER}"
    f"{'=' * 80}\nMSG: builtin_interfaces/Time\n{msgdefs.TIME}")


@dataclass
class Topic:
    """What one JointState topic holds (NaN-free; None for an array the messages leave empty)."""

    names: list[str]
    log_ns: np.ndarray  # int64 [N], the recorder's clock
    stamp_ns: np.ndarray  # int64 [N], the robot's clock (header)
    position: np.ndarray
    velocity: np.ndarray | None
    effort: np.ndarray | None


@dataclass
class Fault:
    """A reading fault from ``onset_s`` (seconds after the topic's first message) on one joint."""

    kind: str  # "frozen" (position holds, velocity 0), "zeroed" (both 0), "offset" (position + value),
    # "bursts" (position + white noise of std value for 0.2 s of every second: a loose connector)
    joint: str
    onset_s: float
    value: float = 0.1


@dataclass
class Written:
    path: Path
    topics: dict[str, Topic] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)  # topic -> messages written


def apply_reading_fault(t_s: np.ndarray, position: np.ndarray, velocity: np.ndarray | None, col: int,
                        fault: Fault) -> tuple[np.ndarray, np.ndarray | None]:
    """Copies of position [N, J] and velocity with ``fault`` on column ``col`` from its onset on."""
    position = position.copy()
    velocity = None if velocity is None else velocity.copy()
    on = t_s >= fault.onset_s
    if fault.kind == "frozen":
        before = np.flatnonzero(~on)
        position[on, col] = position[before[-1], col] if len(before) else position[0, col]
    elif fault.kind == "zeroed":
        position[on, col] = 0.0
    elif fault.kind == "offset":
        position[on, col] += fault.value
    elif fault.kind == "bursts":
        inside = on & ((t_s - fault.onset_s) % 1.0 < 0.2)
        position[inside, col] += np.random.default_rng(col).normal(0.0, fault.value, int(inside.sum()))
    else:
        raise ValueError(f"unknown reading fault {fault.kind!r}")
    if velocity is not None and fault.kind in ("frozen", "zeroed"):
        velocity[on, col] = 0.0
    return position, velocity


def motion(t_s: np.ndarray, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A smooth teleoperated motion per joint (position, velocity): a few sines of 0.05-0.6 Hz."""
    rng = np.random.default_rng(seed)
    f = rng.uniform(0.05, 0.6, (4, n))
    a = rng.uniform(0.05, 0.3, (4, n))
    ph = rng.uniform(0, 2 * np.pi, (4, n))
    arg = 2 * np.pi * f[None] * t_s[:, None, None] + ph[None]
    return (a[None] * np.sin(arg)).sum(1), (a[None] * 2 * np.pi * f[None] * np.cos(arg)).sum(1)


def sample_times(duration_s: float, rate_hz: float, jitter_ms: float, holes, rng) -> np.ndarray:
    """Sample times (s) at ``rate_hz`` with uniform jitter, none inside the holes [(start_s, length_s)]."""
    base = np.arange(0.0, duration_s, 1.0 / rate_hz)
    t = np.sort(np.clip(base + rng.uniform(-jitter_ms, jitter_ms, len(base)) / 1e3, 0.0, None))
    keep = np.ones(len(t), bool)
    for start, length in holes:
        keep &= ~((t >= start) & (t < start + length))
    return t[keep]


class _Log:
    """Messages gathered per topic, written in log-time order by the mcap_ros2 writer."""

    def __init__(self):
        self.rows: list[tuple[int, str, str, dict]] = []

    def joint_states(self, topic: str, tp: Topic, frame_id: str = "") -> None:
        for i in range(len(tp.log_ns)):
            s = int(tp.stamp_ns[i])
            self.rows.append((int(tp.log_ns[i]), topic, msgdefs.JOINT_STATE_TYPE, {
                "header": {"stamp": {"sec": s // 10**9, "nanosec": s % 10**9}, "frame_id": frame_id},
                "name": tp.names, "position": tp.position[i].tolist(),
                "velocity": [] if tp.velocity is None else tp.velocity[i].tolist(),
                "effort": [] if tp.effort is None else tp.effort[i].tolist()}))

    def camera_info(self, topic: str, log_ns: np.ndarray) -> None:
        for t in log_ns:
            s = int(t) - 20_000_000
            self.rows.append((int(t), topic, CAMERA_INFO_TYPE, {
                "header": {"stamp": {"sec": s // 10**9, "nanosec": s % 10**9}, "frame_id": topic.split("/")[2]},
                "height": 480, "width": 640, "distortion_model": "plumb_bob", "d": [0.1, -0.2, 0.0, 0.0, 0.0],
                "k": [600.0, 0, 320, 0, 600, 240, 0, 0, 1], "r": [1.0, 0, 0, 0, 1, 0, 0, 0, 1],
                "p": [600.0, 0, 320, 0, 0, 600, 240, 0, 0, 0, 1, 0], "binning_x": 0, "binning_y": 0,
                "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False}}))

    def write(self, path: Path, chunk_size: int = 256 * 1024, by_time: bool = True) -> dict[str, int]:
        """``by_time=False``: in the order given, each topic's messages as they came (a clock set back)."""
        counts: dict[str, int] = {}
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "wb") as f:
            w = Ros2Writer(f, chunk_size=chunk_size)
            schemas = {msgdefs.JOINT_STATE_TYPE: w.register_msgdef(msgdefs.JOINT_STATE_TYPE, msgdefs.JOINT_STATE),
                       CAMERA_INFO_TYPE: w.register_msgdef(CAMERA_INFO_TYPE, CAMERA_INFO)}
            for t, topic, typ, msg in sorted(self.rows, key=lambda r: r[0]) if by_time else self.rows:
                w.write_message(topic, schemas[typ], msg, log_time=t, publish_time=t)
                counts[topic] = counts.get(topic, 0) + 1
            w.finish()
        return counts


def _clock(t_s: np.ndarray, rng, clock_offset_ms: float) -> tuple[np.ndarray, np.ndarray]:
    """(log_ns, stamp_ns): stamped on the robot at acquisition, logged by the recorder 2-6 ms later."""
    stamp = EPOCH_NS + np.round(t_s * 1e9).astype(np.int64) + int(clock_offset_ms * 1e6)
    log = EPOCH_NS + np.round(t_s * 1e9).astype(np.int64) + rng.integers(2_000_000, 6_000_000, len(t_s))
    return np.sort(log), stamp


def write_teleop_log(path, *, duration_s: float = 20.0, rate_hz: float = 50.0, jitter_ms: float = 6.0,
                     holes=((4.0, 0.09), (9.5, 0.09), (15.2, 0.09)), sides=("left", "right"),
                     leader_effort: bool = False, leader_gripper: bool = True, leader_prefix: str = "",
                     lag_s: float = 0.04,
                     clock_offset_ms: float = 0.0, cameras=("cam_high", "cam_low"), camera_hz: float = 10.0,
                     fault: tuple[str, Fault] | None = None, seed: int = 0) -> Written:
    """Leader and follower arms per side (see the module docstring); ``fault`` = (side, Fault) on a follower.

    ``leader_gripper=False``: the leaders have no gripper joint; ``leader_prefix``: their joints are named
    otherwise (``lead_waist``, ...); ``leader_effort``: they log the torque they command."""
    rng = np.random.default_rng(seed)
    path = Path(path)
    out, log = Written(path), _Log()
    for k, side in enumerate(sides):
        names = list(ARM_JOINTS) + [GRIPPER]
        t_lead = sample_times(duration_s, rate_hz, jitter_ms, holes, rng)
        t_follow = sample_times(duration_s, rate_hz, jitter_ms, holes[::-1] if k else holes, rng)
        pos_l, vel_l = motion(t_lead, 7, seed * 10 + k)
        pos_f, vel_f = motion(t_follow - lag_s, 7, seed * 10 + k)
        offset = np.random.default_rng(ROBOT_SEED + k).uniform(-0.02, 0.02, 6)  # the rig's calibration: every log's
        pos_f[:, :6] += rng.normal(0, 2e-3, (len(t_follow), 6)) + offset
        pos_f[:, 6] *= 0.8  # the follower's gripper is scaled differently
        eff_f = 2.0 * np.cos(pos_f) + 0.3 * vel_f + rng.normal(0, 0.05, pos_f.shape)
        if fault is not None and fault[0] == side:
            pos_f, vel_f = apply_reading_fault(t_follow, pos_f, vel_f, names.index(fault[1].joint), fault[1])
        lead_names = [leader_prefix + n for n in (names if leader_gripper else ARM_JOINTS)]
        ncol = len(lead_names)
        eff_l = (2.0 * np.cos(pos_l) + 0.3 * vel_l)[:, :ncol] if leader_effort else None
        for topic, t, names_, p, v, e in (
                (f"/robot/arm_{side}_lead/joint_states", t_lead, lead_names, pos_l[:, :ncol], vel_l[:, :ncol], eff_l),
                (f"/robot/arm_{side}_follow/joint_states", t_follow, names, pos_f, vel_f, eff_f)):
            log_ns, stamp = _clock(t, rng, clock_offset_ms)
            tp = Topic(names_, log_ns, stamp, p, v, e)
            log.joint_states(topic, tp)
            out.topics[topic] = tp
    for cam in cameras:
        t = np.arange(0.0, duration_s, 1.0 / camera_hz)
        log.camera_info(f"/robot/{cam}/camera_info", EPOCH_NS + np.round(t * 1e9).astype(np.int64) + 7_000_000)
    out.counts = log.write(path)
    return out


def write_franka_log(path, *, duration_s: float = 20.0, rate_hz: float = 100.0, seed: int = 3,
                     fault: Fault | None = None) -> Written:
    """franka_robot_state_broadcaster's measured and desired joint states (same stamps): tau_J is the
    measured torque, tau_J_d the desired one without the gravity the robot compensates by itself."""
    rng = np.random.default_rng(seed)
    path = Path(path)
    out, log = Written(path), _Log()
    t = sample_times(duration_s, rate_hz, 0.5, (), rng)
    q_d, dq_d = motion(t, 7, seed)
    tau_d = 0.5 * dq_d
    q = q_d + rng.normal(0, 1e-4, q_d.shape)
    dq = dq_d + rng.normal(0, 1e-3, q_d.shape)
    tau = tau_d + 5.0 * np.cos(q) + rng.normal(0, 0.05, q_d.shape)
    if fault is not None:
        q, dq = apply_reading_fault(t, q, dq, FRANKA_JOINTS.index(fault.joint), fault)
    log_ns, stamp = _clock(t, rng, 0.0)
    for topic, tp in (("/franka/measured_joint_states", Topic(list(FRANKA_JOINTS), log_ns, stamp, q, dq, tau)),
                      ("/franka/desired_joint_states", Topic(list(FRANKA_JOINTS), log_ns + 1000, stamp, q_d, dq_d,
                                                             tau_d))):
        log.joint_states(topic, tp)
        out.topics[topic] = tp
    out.counts = log.write(path)
    return out


# control_msgs/msg/JointTrajectoryControllerState in three distributions (control_msgs 3.0, 4.4, 5.3).
JTC_LAYOUTS = {
    "old": ["std_msgs/Header header", "string[] joint_names", "trajectory_msgs/JointTrajectoryPoint desired",
            "trajectory_msgs/JointTrajectoryPoint actual", "trajectory_msgs/JointTrajectoryPoint error"],
    "humble": ["std_msgs/Header header", "string[] joint_names", "trajectory_msgs/JointTrajectoryPoint reference",
               "trajectory_msgs/JointTrajectoryPoint feedback", "trajectory_msgs/JointTrajectoryPoint error",
               "trajectory_msgs/JointTrajectoryPoint output", "trajectory_msgs/JointTrajectoryPoint desired",
               "trajectory_msgs/JointTrajectoryPoint actual", "string[] multi_dof_joint_names",
               *[f"trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_{n}"
                 for n in ("reference", "feedback", "error", "output", "desired", "actual")]],
    "jazzy": ["std_msgs/Header header", "string[] joint_names", "trajectory_msgs/JointTrajectoryPoint reference",
              "trajectory_msgs/JointTrajectoryPoint feedback", "trajectory_msgs/JointTrajectoryPoint error",
              "trajectory_msgs/JointTrajectoryPoint output", "string[] multi_dof_joint_names",
              *[f"trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_{n}"
                for n in ("reference", "feedback", "error", "output")], "float64 speed_scaling_factor"],
}
JTC_TYPE = "control_msgs/msg/JointTrajectoryControllerState"
JTC_TOPIC = "/scaled_joint_trajectory_controller/controller_state"


def write_jtc_bag(path, layout: str, *, output_effort: bool = True, duration_s: float = 10.0,
                  rate_hz: float = 100.0, seed: int = 5, weak: tuple[str, float, float] | None = None) -> Written:
    """A rosbag2 folder (MCAP storage) by ``rosbags``: ``/joint_states`` and the JTC's controller state.

    The set point goes into ``desired`` (``old``), ``reference`` (``jazzy``) or both (``humble``);
    ``output.effort`` holds the commanded torque when ``output_effort`` (an effort-commanded arm),
    else ``output`` is empty (a position-controlled one), as ros2_controllers fills it. The UR
    driver's ``/joint_states`` effort is the motor current (A), not the torque. ``weak`` =
    (joint, onset_s, gain): that joint's drive delivers ``gain`` times its command from then on.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = {"old": Stores.ROS2_FOXY, "humble": Stores.ROS2_HUMBLE, "jazzy": Stores.ROS2_JAZZY}[layout]
    ts = get_typestore(store)
    ts.register(get_types_from_msg("\n".join(JTC_LAYOUTS[layout]) + "\n", JTC_TYPE))
    State, Point = ts.types[JTC_TYPE], ts.types["trajectory_msgs/msg/JointTrajectoryPoint"]
    MultiPoint = ts.types["trajectory_msgs/msg/MultiDOFJointTrajectoryPoint"]
    JointState, Header = ts.types["sensor_msgs/msg/JointState"], ts.types["std_msgs/msg/Header"]
    Time, Duration = ts.types["builtin_interfaces/msg/Time"], ts.types["builtin_interfaces/msg/Duration"]
    rng = np.random.default_rng(seed)
    t = sample_times(duration_s, rate_hz, 0.3, (), rng)
    ref, dref = motion(t, 6, seed)
    q = ref + rng.normal(0, 2e-3, ref.shape)
    dq = dref + rng.normal(0, 1e-2, ref.shape)
    torque = 3.0 * np.cos(ref) + 0.2 * dref
    delivered = torque.copy()
    if weak is not None:
        delivered[t >= weak[1], UR_JOINTS.index(weak[0])] *= weak[2]
    current = delivered / 0.12 + rng.normal(0, 0.1, ref.shape)  # the UR driver logs amperes as effort
    log_ns, stamp = _clock(t, rng, 0.0)
    path = Path(path)
    out = Written(path)
    out.topics["/joint_states"] = Topic(list(UR_JOINTS), log_ns, stamp, q, dq, current)
    out.topics[JTC_TOPIC] = Topic(list(UR_JOINTS), log_ns + 200_000, stamp, ref, dref,
                                  torque if output_effort else None)
    empty = np.zeros(0)
    none = Duration(sec=0, nanosec=0)

    def point(p=empty, v=empty, e=empty) -> object:
        return Point(positions=np.asarray(p, float), velocities=np.asarray(v, float), accelerations=empty,
                     effort=np.asarray(e, float), time_from_start=none)

    with Writer(path, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        js = w.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=ts)
        jtc = w.add_connection(JTC_TOPIC, JTC_TYPE, typestore=ts)
        for i in range(len(t)):
            h = Header(stamp=Time(sec=int(stamp[i] // 10**9), nanosec=int(stamp[i] % 10**9)), frame_id="")
            w.write(js, int(log_ns[i]), ts.serialize_cdr(JointState(header=h, name=list(UR_JOINTS), position=q[i],
                                                                    velocity=dq[i], effort=current[i]),
                                                         "sensor_msgs/msg/JointState"))
            setpoint, actual = point(ref[i], dref[i]), point(q[i], dq[i])
            err = point(ref[i] - q[i], dref[i] - dq[i])
            fields = {"header": h, "joint_names": list(UR_JOINTS), "error": err}
            if layout == "old":
                fields.update(desired=setpoint, actual=actual)
            else:
                fields.update(reference=setpoint, feedback=actual,
                              output=point(e=torque[i]) if output_effort else point(),
                              multi_dof_joint_names=[],
                              **{f"multi_dof_{n}": MultiPoint(transforms=[], velocities=[], accelerations=[],
                                                              time_from_start=none)
                                 for n in ("reference", "feedback", "error", "output")})
                if layout == "humble":
                    fields.update(desired=setpoint, actual=actual,
                                  multi_dof_desired=MultiPoint(transforms=[], velocities=[], accelerations=[],
                                                               time_from_start=none),
                                  multi_dof_actual=MultiPoint(transforms=[], velocities=[], accelerations=[],
                                                              time_from_start=none))
                else:
                    fields.update(speed_scaling_factor=1.0)
            w.write(jtc, int(log_ns[i]) + 200_000, ts.serialize_cdr(State(**fields), JTC_TYPE))
    out.counts = {"/joint_states": len(t), JTC_TOPIC: len(t)}
    return out


def inject_fault(src, dst, *, topic: str, fault: Fault) -> Path:
    """Copy the MCAP file ``src`` to ``dst`` with the JointState ``topic``'s reading faulty from
    ``fault.onset_s`` (seconds after the topic's first message) on: as a recorded follower would
    read with a frozen, zeroed or offset encoder. Every other record is copied unchanged."""
    def faulty(t_s, names, pos, vel, eff):
        return (*apply_reading_fault(t_s, pos, vel, names.index(fault.joint), fault), eff)

    return rewrite_joint_states(src, dst, topic=topic, edit=faulty)


def rewrite_joint_states(src, dst, *, topic: str, edit) -> Path:
    """Copy the MCAP file ``src`` to ``dst`` with the JointState ``topic``'s arrays replaced by
    ``edit(t_s, names, position, velocity, effort)`` -> (position, velocity, effort) ([messages, joints]
    each; velocity and effort None where the messages carry none). Every other record is copied unchanged."""
    from mcap.reader import make_reader
    from mcap.writer import Writer
    from mcap_ros2._dynamic import serialize_dynamic
    from mcap_ros2.decoder import DecoderFactory

    src, dst = Path(src), Path(dst)
    with open(src, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        rows = list(reader.iter_decoded_messages(log_time_order=False))
        metadata = list(reader.iter_metadata())
    target = [(i, m) for i, (_s, c, _m, m) in enumerate(rows) if c.topic == topic]
    if not target:
        raise ValueError(f"{src} has no messages on {topic}")
    t0 = min(r[2].log_time for r in (rows[i] for i, _ in target))
    t_s = np.array([(rows[i][2].log_time - t0) / 1e9 for i, _ in target])
    names = list(target[0][1].name)
    pos = np.array([m.position for _, m in target])
    vel = np.array([m.velocity for _, m in target]) if len(target[0][1].velocity) else None
    eff = np.array([m.effort for _, m in target]) if len(target[0][1].effort) else None
    pos, vel, eff = edit(t_s, names, pos, vel, eff)
    schema = rows[target[0][0]][0]
    encode = serialize_dynamic(schema.name, schema.data.decode())[schema.name]
    new = {}
    for k, (i, m) in enumerate(target):
        m.position = pos[k].tolist()
        if vel is not None:
            m.velocity = vel[k].tolist()
        if eff is not None:
            m.effort = eff[k].tolist()
        new[i] = encode(m)
    with open(dst, "wb") as f:
        w = Writer(f)
        w.start(profile=header.profile, library=header.library)
        schema_ids, channel_ids = {}, {}
        for i, (s, c, msg, _decoded) in enumerate(rows):
            if s.id not in schema_ids:
                schema_ids[s.id] = w.register_schema(s.name, s.encoding, s.data)
            if c.id not in channel_ids:
                channel_ids[c.id] = w.register_channel(c.topic, c.message_encoding, schema_ids[s.id], c.metadata)
            w.add_message(channel_ids[c.id], log_time=msg.log_time, data=new.get(i, msg.data),
                          publish_time=msg.publish_time, sequence=msg.sequence)
        for md in metadata:
            w.add_metadata(md.name, md.metadata)
        w.finish()
    return dst
