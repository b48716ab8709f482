"""What real robots record, read and mapped: leader/follower arms, Franka's desired states, JTC controller
states in two layouts, true topic counts, bad mappings, and per-arm diagnosis (fixtures: tests/robots.py)."""

import json
from pathlib import Path
import shlex

import numpy as np
import polars as pl
import pytest
import yaml
from foreign import write_foreign_log
from mcap.reader import make_reader
from robots import (ARM_JOINTS, FRANKA_JOINTS, GRIPPER, JTC_TOPIC, UR_JOINTS, Fault, inject_fault,
                    rewrite_joint_states, write_franka_log, write_jtc_bag, write_teleop_log)
from rrd import read_rrd

from diagnose import Diagnoser, TrainConfig, fit_on_windows, load_windows, replay_to_rerun
from replay import (AmbiguousTopicError, ChangingJointsError, ConfigError, MissingJointError, MissingTopicError,
                    SimulationConfig, TopicTypeError, get_fault, read_arm_logs, read_joint_log, simulate_folder)

LEFT, RIGHT = "/robot/arm_left_follow/joint_states", "/robot/arm_right_follow/joint_states"
LEFT_LEAD, RIGHT_LEAD = "/robot/arm_left_lead/joint_states", "/robot/arm_right_lead/joint_states"
FOLLOW_GLOB, LEAD_GLOB = "/robot/*_follow/joint_states", "/robot/*_lead/joint_states"
SIX = ",".join(ARM_JOINTS)


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("robots")
    out = {"teleop": write_teleop_log(d / "teleop.mcap"), "franka": write_franka_log(d / "franka.mcap")}
    for layout in ("old", "humble", "jazzy"):
        out[f"jtc-{layout}"] = write_jtc_bag(d / f"jtc-{layout}", layout, output_effort=layout != "humble")
    return out


def _counts_by_mcap_reader(path) -> tuple[dict, dict]:
    """(topic -> messages iterated by the mcap library, topic -> count in the file's summary)."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        channels = summary.channels
        listed = {channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}
        seen: dict[str, int] = {}
        for _s, channel, _m in reader.iter_messages():
            seen[channel.topic] = seen.get(channel.topic, 0) + 1
    return seen, listed


def _mcap_of(path):
    return next(path.glob("*.mcap")) if path.is_dir() else path


@pytest.mark.parametrize("name", ["teleop", "franka", "jtc-old", "jtc-humble", "jtc-jazzy"])
def test_inspect_counts_every_topic_exactly(cli, logs, name):
    written = logs[name]
    d = json.loads(cli("inspect", written.path, "--json", check_rc=0).stdout)
    counts = {t["topic"]: t["messages"] for t in d["topics"]}
    seen, listed = _counts_by_mcap_reader(_mcap_of(written.path))
    assert counts == seen == listed and d["counts_checked_against_summary"]
    assert all(counts[t] == n for t, n in written.counts.items()) and set(counts) == set(written.counts)
    if written.path.is_dir():  # rosbags' own record of what it wrote agrees too
        info = yaml.safe_load((written.path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        assert counts == {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}


def test_inspect_counts_records_outside_chunks_and_unindexed(cli, tmp_path):
    """Counting does not lean on indexes: chunks without message indexes, and messages outside chunks."""
    from mcap.writer import IndexType, Writer

    from replay.mcap import msgdefs
    from replay.mcap.cdr import JointStateLayout, encode_joint_states

    t = 10**18 + np.arange(300, dtype=np.int64) * 10_000_000
    pos = np.sin(np.arange(300) / 20.0)[:, None]
    payloads = encode_joint_states(JointStateLayout.build(["a"]), t, pos, pos, pos)
    for name, kw in (("unindexed", {"index_types": IndexType.NONE, "chunk_size": 2048}),
                     ("unchunked", {"use_chunking": False})):
        path = tmp_path / f"{name}.mcap"
        with open(path, "wb") as f:
            w = Writer(f, **kw)
            w.start(profile="ros2")
            sid = w.register_schema(msgdefs.JOINT_STATE_TYPE, "ros2msg", msgdefs.JOINT_STATE.encode())
            js = w.register_channel("/joint_states", "cdr", sid)
            other = w.register_channel("/diagnostics_json", "json", 0)
            for i, ti in enumerate(t):
                w.add_message(js, log_time=int(ti), data=payloads[i].tobytes(), publish_time=int(ti))
                if i % 3 == 0:
                    w.add_message(other, log_time=int(ti), data=b'{"ok": true}', publish_time=int(ti))
            w.finish()
        d = json.loads(cli("inspect", path, "--json", check_rc=0).stdout)
        seen, listed = _counts_by_mcap_reader(path)
        assert {x["topic"]: x["messages"] for x in d["topics"]} == seen == listed == {"/joint_states": 300,
                                                                                       "/diagnostics_json": 100}
        assert d["arms"][0]["samples"] == 300


def test_inspect_teleop_finds_leaders_and_suggests_flags(cli, logs):
    path = logs["teleop"].path
    d = json.loads(cli("inspect", path, "--json", check_rc=0).stdout)
    by_topic = {j["topic"]: j for j in d["joint_topics"]}
    assert set(by_topic) == {LEFT, RIGHT, LEFT_LEAD, RIGHT_LEAD}  # camera_info is not joint data
    for topic, j in by_topic.items():
        assert j["joints"] == [*ARM_JOINTS, GRIPPER] and 49 < j["rate_hz"] < 51 and j["period_jitter_ms"] > 2
        assert len(j["gaps"]) == 3 and all(0.08 < g["end_s"] - g["start_s"] < 0.16 for g in j["gaps"])
        assert j["empty"] == (["effort"] if "lead" in topic else []) and j["nonfinite_samples"] == 0
        assert -6.5 < j["header_minus_log_time_ms"] < -1.5 and j["joint_set_changes"] == []
    pairs = sorted((p["leader"], p["follower"], p["lag_ms"]) for p in d["pairs"])
    assert [p[:2] for p in pairs] == [(LEFT_LEAD, LEFT), (RIGHT_LEAD, RIGHT)]  # not left with right
    assert all(20 <= p[2] <= 60 for p in pairs)  # the follower lags 40 ms
    assert d["arms"] == [] and "4 JointState topics and no --joint-topic" in d["mapping_note"]
    assert d["flags"] == f"--joint-topic {LEFT},{RIGHT} --reference-topic {LEFT_LEAD},{RIGHT_LEAD} --joint-names {SIX}"
    text = cli("inspect", path, check_rc=0).stdout
    assert f"{LEFT_LEAD} leads {LEFT}" in text and "empty: effort" in text
    assert f"to diagnose it: jointdiag replay {path} --model MODEL {d['flags']}" in text
    # The suggested flags map the log: inspect with them shows both arms and their signals.
    mapped = json.loads(cli("inspect", path, "--json", *shlex.split(d["flags"]), check_rc=0).stdout)
    assert [a["joint_topic"] for a in mapped["arms"]] == [LEFT, RIGHT]
    assert all(a["signals"] == ["position", "velocity", "effort", "reference", "reference_velocity"]
               for a in mapped["arms"])


def test_inspect_a_follower_joint_that_never_reads_a_number(cli, logs, tmp_path):
    """A dead encoder (NaN throughout on one follower joint): the pair is still found, that joint's figures
    are null in strict JSON, and no numpy warning reaches the user."""
    elbow = ARM_JOINTS.index("elbow")

    def dead(t_s, names, pos, vel, eff):
        pos, vel = pos.copy(), vel.copy()
        pos[:, elbow] = vel[:, elbow] = np.nan
        return pos, vel, eff

    path = rewrite_joint_states(logs["teleop"].path, tmp_path / "dead-elbow.mcap", topic=LEFT, edit=dead)
    proc = cli("inspect", path, "--json", check_rc=0)
    assert proc.stderr == ""

    def no_nan(name):
        raise AssertionError(f"{name} in the JSON")

    d = json.loads(proc.stdout, parse_constant=no_nan)
    pair = next(p for p in d["pairs"] if p["follower"] == LEFT)
    assert pair["leader"] == LEFT_LEAD and pair["mean_offset"]["elbow"] is None
    assert pair["joint_correlation"]["elbow"] is None and abs(pair["mean_offset"]["waist"]) < 0.1
    assert next(j for j in d["joint_topics"] if j["topic"] == LEFT)["nonfinite_samples"] > 0
    assert cli("inspect", path, check_rc=0).stderr == ""


def test_leader_follower_arms_read_as_asked(logs):
    w = logs["teleop"]
    arms = read_arm_logs(w.path, joint_topic=[LEFT, RIGHT], reference_topic=f"{LEFT_LEAD},{RIGHT_LEAD}",
                         joints=list(ARM_JOINTS))
    globbed = read_arm_logs(w.path, joint_topic=FOLLOW_GLOB, reference_topic=LEAD_GLOB, joints=list(ARM_JOINTS))
    assert [a.topic for a in arms] == [a.topic for a in globbed] == [LEFT, RIGHT]
    for arm, glob_arm in zip(arms, globbed):
        follow, lead = w.topics[arm.topic], w.topics[arm.reference_topic]
        assert arm.names == list(ARM_JOINTS) and arm.arm == arm.topic[1:].removesuffix("/joint_states")
        assert arm.signals == ("position", "velocity", "effort", "reference", "reference_velocity")
        assert arm.command is None  # the leader logs no effort: no command, not NaN, not zero
        np.testing.assert_array_equal(arm.time_ns, follow.log_ns)
        np.testing.assert_array_equal(arm.position, follow.position[:, :6])
        # The leader's reading on the follower's clock; inside the leader's holes it stays a hole.
        t0 = lead.log_ns[0]
        expect = np.interp(arm.time_ns - t0, lead.log_ns - t0, lead.position[:, 0])
        hole = np.isnan(arm.reference[:, 0])
        np.testing.assert_allclose(arm.reference[~hole, 0], expect[~hole], atol=1e-12)
        gap = np.diff(lead.log_ns).max()
        assert 0 < hole.sum() < 20 and gap > 80e6
        assert arm.sources["reference"] == f"{arm.reference_topic} position" and "command" not in arm.sources
        np.testing.assert_array_equal(glob_arm.reference, arm.reference)
    by_header = read_arm_logs(w.path, joint_topic=FOLLOW_GLOB, time_source="header")
    np.testing.assert_array_equal(by_header[0].time_ns, w.topics[LEFT].stamp_ns)


def test_one_arm_with_the_leader_as_reference_and_a_gripper_left_out(logs):
    arm = read_joint_log(logs["teleop"].path, joint_topic=LEFT, reference_topic=LEFT_LEAD)
    assert arm.names == [*ARM_JOINTS, GRIPPER] and arm.reference.shape == arm.position.shape
    with pytest.raises(AmbiguousTopicError, match="2 arms"):
        read_joint_log(logs["teleop"].path, joint_topic=FOLLOW_GLOB)


def test_auto_detection(logs):
    with pytest.raises(AmbiguousTopicError, match=f"4 JointState topics and no --joint-topic to choose: {LEFT}, "):
        read_joint_log(logs["teleop"].path)
    franka = read_joint_log(logs["franka"].path)  # measured + desired: no flag needed
    w = logs["franka"]
    assert franka.topic == "/franka/measured_joint_states" and franka.reference_topic == "/franka/desired_joint_states"
    assert franka.names == list(FRANKA_JOINTS) and len(franka.signals) == 6
    desired = w.topics["/franka/desired_joint_states"]
    np.testing.assert_array_equal(franka.command, desired.effort)  # tau_J_d: the same samples (same stamps)


@pytest.mark.parametrize("layout", ["old", "humble", "jazzy"])
def test_controller_state_layouts(logs, layout):
    w = logs[f"jtc-{layout}"]
    log = read_joint_log(w.path)  # a rosbag2 folder written by rosbags; the JTC found by itself
    jtc = w.topics[JTC_TOPIC]
    assert log.topic == "/joint_states" and log.reference_topic == JTC_TOPIC and log.names == list(UR_JOINTS)
    # Logged 0.2 ms after each joint state, stamped by the same controller update: paired by stamp.
    np.testing.assert_array_equal(log.reference, jtc.position)
    np.testing.assert_array_equal(log.reference_velocity, jtc.velocity)
    point = "desired" if layout == "old" else "reference"
    assert log.sources["reference"] == f"{JTC_TOPIC} {point}.positions"
    if layout == "jazzy":  # output.effort: the torque an effort-commanded arm was asked for
        np.testing.assert_array_equal(log.command, jtc.effort)
        assert log.sources["command"] == f"{JTC_TOPIC} output.effort"
    else:  # no output (old layout) or an empty one (position-commanded): no command
        assert log.command is None and "command" not in log.signals
    np.testing.assert_array_equal(log.effort, w.topics["/joint_states"].effort)  # amperes, as the UR driver logs


@pytest.mark.parametrize("layout", ["old", "humble", "jazzy"])
def test_controller_states_decode_in_bulk_as_the_general_decoder_does(logs, layout):
    from replay.joint_log import Scanned
    from replay.mapping import read_options

    path = logs[f"jtc-{layout}"].path
    fast, general = read_joint_log(path), read_joint_log(path, fast=False)
    assert fast.signals == general.signals and fast.sources == general.sources
    for name in fast.signals:
        np.testing.assert_array_equal(getattr(fast, name), getattr(general, name), err_msg=name)
    jtc = Scanned.of(path, read_options()).decoded(JTC_TOPIC)
    assert jtc.bulk == len(jtc.time_ns) and jtc.general == 0  # one fixed layout: no message decoded one by one


@pytest.mark.parametrize("kind", ["frozen", "zeroed", "offset"])
def test_injected_reading_fault(logs, tmp_path, kind):
    src = logs["teleop"].path
    out = inject_fault(src, tmp_path / f"{kind}.mcap", topic=LEFT, fault=Fault(kind, "elbow", 8.0, 0.1))
    before = read_joint_log(src, joint_topic=LEFT)
    after = read_joint_log(out, joint_topic=LEFT)
    on = after.time_s >= 8.0
    e = after.names.index("elbow")
    expect = {"frozen": before.position[~on, e][-1], "zeroed": 0.0}.get(kind)
    if expect is None:
        np.testing.assert_allclose(after.position[on, e], before.position[on, e] + 0.1)
        np.testing.assert_array_equal(after.velocity[:, e], before.velocity[:, e])
    else:
        assert np.all(after.position[on, e] == expect) and np.all(after.velocity[on, e] == 0.0)
    np.testing.assert_array_equal(after.position[~on], before.position[~on])
    np.testing.assert_array_equal(np.delete(after.position, e, 1), np.delete(before.position, e, 1))
    assert after.topics == before.topics  # every other record copied


def _small_model(root, input_name: str, faults, epochs: int) -> Path:
    simulate_folder(root / "train", [get_fault(f) for f in faults], 3, SimulationConfig(duration_s=8.0), seed=1,
                    progress=False)
    res = fit_on_windows(load_windows(root / "train", input_name, window=100, stride=25, progress=False), "mlp",
                         input_name, "run", TrainConfig(epochs=epochs), progress=False)
    res.attach_maps()
    res.diagnoser.save(root / "m.pt")
    return root / "m.pt"


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    """The fused input has no torque model of its training arm, so it reads arms of any size uncalibrated."""
    return _small_model(tmp_path_factory.mktemp("model"), "fused", ("F3", "F8", "F10"), epochs=2)


@pytest.fixture(scope="module")
def multi_model(tmp_path_factory):
    """A multi-input model: it reads the command, and says so when a log has none."""
    return _small_model(tmp_path_factory.mktemp("multi"), "multi", ("F3", "F10"), epochs=1)


@pytest.fixture(scope="module")
def bad_logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad")
    write_teleop_log(d / "no-gripper-lead.mcap", duration_s=6.0, leader_gripper=False, cameras=())
    write_teleop_log(d / "renamed-lead.mcap", duration_s=6.0, leader_prefix="lead_", cameras=())
    t = 10**18 + np.arange(600, dtype=np.int64) * 10_000_000
    names = [["a", "b", "c"] if i < 300 else ["a", "b", "d"] for i in range(600)]  # a tool change at 3 s
    vals = [[0.1 * i] * 3 for i in range(600)]
    write_foreign_log(d / "tool-change.mcap", t, names, vals, vals, vals)
    return d


BAD = {  # case: (log, flags, what the one line says)
    "reference-fewer-joints": ("no-gripper-lead.mcap", ["--joint-topic", LEFT, "--reference-topic", LEFT_LEAD],
                               f"the reference topic {LEFT_LEAD} lacks joint(s) gripper of the arm {LEFT}"),
    "reference-other-joints": ("renamed-lead.mcap", ["--joint-topic", LEFT, "--reference-topic", LEFT_LEAD],
                               "its joints are other joints than the arm's"),
    "glob-matches-nothing": ("no-gripper-lead.mcap", ["--joint-topic", "/robot/*_puppet/joint_states"],
                             "--joint-topic /robot/*_puppet/joint_states matches no topic"),
    "joints-change": ("tool-change.mcap", ["--joint-names", "a,b,c"],
                      "the joint set of /joint_states changes mid-log: c named only"),
    "not-joint-data": ("teleop.mcap", ["--joint-topic", "/robot/cam_high/camera_info"],
                       "topic /robot/cam_high/camera_info has type sensor_msgs/msg/CameraInfo, not "
                       "sensor_msgs/msg/JointState"),
    "reference-not-joint-data": ("teleop.mcap", ["--joint-topic", LEFT, "--reference-topic", "/robot/cam_low/camera_info"],
                                 "has type sensor_msgs/msg/CameraInfo, not sensor_msgs/msg/JointState or "
                                 "control_msgs/msg/JointTrajectoryControllerState"),
    "ambiguous": ("teleop.mcap", [], "4 JointState topics and no --joint-topic to choose"),
    "no-command": ("jtc-humble", [], "need command, which this log lacks"),
}


READ_BY_REPLAY = {"ambiguous", "no-command"}  # the rest by inspect (it starts faster: no torch)


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_mappings_are_one_line(cli, logs, bad_logs, model, multi_model, tmp_path, case):
    name, flags, message = BAD[case]
    log = bad_logs / name if (bad_logs / name).exists() else logs[name.removesuffix(".mcap")].path
    if case in READ_BY_REPLAY:
        proc = cli("replay", log, "--model", multi_model, "--save", tmp_path / "out.rrd", *flags)
    else:
        proc = cli("inspect", log, *flags)
    assert proc.returncode == 2 and message in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
    assert "Traceback" not in proc.stderr and not list(tmp_path.iterdir())  # nothing half-written
    if not flags:  # without flags inspect still describes the log
        assert cli("inspect", log, check_rc=0).stdout


def test_readers_raise_the_projects_errors(logs, bad_logs):
    with pytest.raises(MissingJointError):
        read_joint_log(bad_logs / "no-gripper-lead.mcap", joint_topic=LEFT, reference_topic=LEFT_LEAD)
    assert read_joint_log(bad_logs / "no-gripper-lead.mcap", joint_topic=LEFT, reference_topic=LEFT_LEAD,
                          joints=list(ARM_JOINTS)).names == list(ARM_JOINTS)  # the joints both have: fine
    with pytest.raises(MissingTopicError):
        read_arm_logs(logs["teleop"].path, joint_topic="/nothing/*")
    with pytest.raises(TopicTypeError):
        read_arm_logs(logs["teleop"].path, joint_topic="/robot/*/camera_info")
    with pytest.raises(ChangingJointsError):
        read_joint_log(bad_logs / "tool-change.mcap")
    assert read_joint_log(bad_logs / "tool-change.mcap", joints=["a", "b"]).names == ["a", "b"]
    with pytest.raises(TypeError, match="unknown read option"):
        read_joint_log(logs["teleop"].path, joint_topics=LEFT)


@pytest.fixture(scope="module")
def teleop_100hz(tmp_path_factory):
    """Two arms whose leaders log the torque they command, at the model's 100 Hz."""
    d = tmp_path_factory.mktemp("teleop100")
    return write_teleop_log(d / "dual.mcap", duration_s=6.0, rate_hz=100.0, jitter_ms=1.0, leader_effort=True,
                            holes=(), seed=4).path


def test_replay_diagnoses_each_arm_into_one_recording(cli, model, teleop_100hz, tmp_path):
    out = tmp_path / "dual.rrd"
    proc = cli("replay", teleop_100hz, "--model", model, "--save", out, "--json", "--joint-topic", FOLLOW_GLOB,
               "--reference-topic", LEAD_GLOB, "--joint-names", SIX, check_rc=0)
    d = json.loads(proc.stdout.split("\nsaved")[0])
    assert [a["summary"]["topic"] for a in d["arms"]] == [LEFT, RIGHT]
    assert all(a["summary"]["joints"] == list(ARM_JOINTS) and a["summary"]["windows"] > 0 for a in d["arms"])
    assert {w["topic"] for w in d["arms"][1]["windows"]} == {RIGHT}
    _, ents = read_rrd(out)
    for arm in ("robot/arm_left_follow", "robot/arm_right_follow"):
        assert f"/joints/{arm}/elbow/angle/position" in ents and f"/joints/{arm}/wrist_rotate/probability" in ents
        assert f"/tsne/output/{arm}/waist" in ents
    log = read_joint_log(teleop_100hz, joint_topic=RIGHT)
    pos = ents["/joints/robot/arm_right_follow/elbow/angle/position"]
    values = np.array([v for v in pos["Scalars:scalars"] if v is not None]).reshape(-1)
    np.testing.assert_array_equal(values, log.position[:, ARM_JOINTS.index("elbow")])
    with pytest.raises(ConfigError, match="--speed paces one arm"):
        replay_to_rerun(teleop_100hz, Diagnoser.load(model), save=tmp_path / "paced.rrd", speed=2.0,
                        read_options={"joint_topic": FOLLOW_GLOB, "reference_topic": LEAD_GLOB})
    assert not (tmp_path / "paced.rrd").exists()


def test_batch_rows_per_arm_and_error_rows(cli, model, logs, bad_logs, teleop_100hz, tmp_path):
    folder = tmp_path / "logs"
    folder.mkdir()
    for p in (teleop_100hz, bad_logs / "no-gripper-lead.mcap", logs["franka"].path):
        (folder / p.name).write_bytes(p.read_bytes())
    out = tmp_path / "report"
    s = json.loads(cli("batch", folder, "--model", model, "--out", out, "--json", "--joint-topic", FOLLOW_GLOB,
                       "--reference-topic", LEAD_GLOB, check_rc=0).stdout)
    runs = pl.read_parquet(out / "runs.parquet").sort("file", "topic")
    ok = runs.filter(pl.col("status") == "ok")
    assert ok["topic"].to_list() == [LEFT, RIGHT] and set(ok["file"].str.split("/").list.last()) == {"dual.mcap"}
    errors = runs.filter(pl.col("status") == "error")
    msgs = " ".join(errors["message"])
    assert errors.height == 2 and s["errors"] == 2 and "lacks joint(s) gripper" in msgs and "matches no topic" in msgs
    windows = pl.read_parquet(out / "windows.parquet")
    assert set(windows["topic"]) == {LEFT, RIGHT} and windows.group_by("topic", "joint").len().height == 14
    assert windows.height == (ok["windows"] * ok["joints"].list.len()).sum()
    # The same logs without the mapping: other parts (the options are in the key), the dual log ambiguous.
    s2 = json.loads(cli("batch", folder, "--model", model, "--out", out, "--json", check_rc=0).stdout)
    assert s2["skipped"] == 0 and s2["runs"] == 3
    runs2 = pl.read_parquet(out / "runs.parquet")
    assert "no --joint-topic to choose" in " ".join(runs2["message"].drop_nulls())


def test_inspect_a_log_without_joint_data(cli, tmp_path):
    path = write_teleop_log(tmp_path / "cameras.mcap", duration_s=2.0, sides=()).path
    d = json.loads(cli("inspect", path, "--json", check_rc=0).stdout)
    assert {t["topic"]: t["messages"] for t in d["topics"]} == {"/robot/cam_high/camera_info": 20,
                                                               "/robot/cam_low/camera_info": 20}
    assert d["joint_topics"] == [] and d["arms"] == [] and "no sensor_msgs/msg/JointState topic" in d["mapping_note"]
    assert "no joint data" in cli("inspect", path, check_rc=0).stdout
