"""read_joint_log on our logs and on logs written the way real robots and other tools write them."""

import math
import warnings

import numpy as np
import pytest
import yaml
from foreign import write_foreign_log

from replay import (CorruptLogError, LogError, LogWarning, MissingJointError, MissingTopicError, NotMcapError, RunSpec,
                    SimulationConfig, get_fault, simulate_runs, write_run_log)
from replay import MULTI_CHANNELS, TruncatedLogWarning, read_joint_log, require_signals


@pytest.fixture(scope="module")
def our_log(tmp_path_factory):
    runs = simulate_runs(SimulationConfig(duration_s=30.0, joints=2),
                         [RunSpec(get_fault("F3"), fault_joint=0, onset_s=12.0, seed=2, index=1)])
    path = tmp_path_factory.mktemp("ours") / "F3-actuator-stuck-0001.mcap"
    write_run_log(path, runs, 0)
    return path, runs


@pytest.fixture(scope="module")
def robot_log(tmp_path_factory):
    """8 joints in a new order every message, 500 Hz with jitter, header stamps 3 ms early, extra topic."""
    rng = np.random.default_rng(1)
    n, joints = 1500, [f"j{k}" for k in range(8)]
    t = (1_650_000_000 * 10**9 + np.cumsum(rng.normal(2_000_000, 150_000, n))).astype(np.int64)
    truth = {name: rng.standard_normal((n, 3)) for name in joints}
    names, pos, vel, eff = [], [], [], []
    for i in range(n):
        order = rng.permutation(joints)
        names.append(list(order))
        pos.append([truth[j][i, 0] for j in order])
        vel.append([truth[j][i, 1] for j in order])
        eff.append([truth[j][i, 2] for j in order])
    path = tmp_path_factory.mktemp("robot") / "robot.mcap"
    write_foreign_log(path, t, names, pos, vel, eff, header_offset_ns=-3_000_000)
    return path, t, truth


def test_our_log_reads_back_exactly(our_log):
    path, runs = our_log
    log = read_joint_log(path)
    assert log.names == ["joint_1", "joint_2"] and len(log) == 3000
    assert log.time_ns.dtype == np.int64 and log.position.dtype == np.float64
    np.testing.assert_array_equal(log.time_ns - log.time_ns[0], np.arange(3000) * 10_000_000)
    for name in ("position", "velocity", "effort", "reference", "reference_velocity", "command"):
        np.testing.assert_array_equal(getattr(log, name), getattr(runs, name)[0], err_msg=name)
    assert log.decoded_bulk == 3000 and log.decoded_general == 0
    assert log.run["fault_id"] == "F3" and log.run_id == "F3-actuator-stuck-0001"
    labels = log.labels()
    assert np.all(labels[log.time_s < 12.0] == 9) and np.all(labels[log.time_s >= 12.0, 0] == 2)
    assert np.all(labels[:, 1] == 9)


@pytest.mark.parametrize("which", ["ours", "robot"])
def test_bulk_and_general_decoders_agree(which, our_log, robot_log):
    path = our_log[0] if which == "ours" else robot_log[0]
    fast, general = read_joint_log(path), read_joint_log(path, fast=False)
    assert general.decoded_bulk == 0 and general.decoded_general == len(general)
    assert fast.decoded_bulk > 0
    assert fast.names == general.names
    for name in ("time_ns", "header_stamp_ns", "position", "velocity", "effort"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(general, name), err_msg=name)


def test_robot_layout_shuffled_joints_jitter_header_stamps(robot_log):
    path, t, truth = robot_log
    log = read_joint_log(path, joints=sorted(truth), ground_truth_topic=None)
    assert log.names == sorted(truth)
    np.testing.assert_array_equal(log.time_ns, t)
    for j, name in enumerate(log.names):
        np.testing.assert_array_equal(log.position[:, j], truth[name][:, 0])
        np.testing.assert_array_equal(log.effort[:, j], truth[name][:, 2])
    np.testing.assert_array_equal(log.header_stamp_ns, t - 3_000_000)
    by_header = read_joint_log(path, time_source="header")
    np.testing.assert_array_equal(by_header.time_ns, t - 3_000_000)
    assert 450 < log.rate_hz < 550
    assert log.reference is None and "/rosout_text" in log.topics
    assert log.topics["/joint_states"] == ("sensor_msgs/msg/JointState", 1500)


def test_joint_subsets_per_message_and_empty_arrays(tmp_path):
    t = 10**18 + np.arange(200, dtype=np.int64) * 10_000_000
    names = [["a", "b"] if i % 2 == 0 else ["c"] for i in range(200)]
    pos = [[i, -i] if i % 2 == 0 else [10.0 * i] for i in range(200)]
    path = tmp_path / "split.mcap"
    write_foreign_log(path, t, names, pos, [[]] * 200, [[]] * 200)
    log = read_joint_log(path)
    assert log.names == ["a", "b", "c"]
    assert log.velocity is None and log.effort is None  # no message carries them: absent, not NaN
    assert log.signals == ("position",)
    np.testing.assert_array_equal(log.position[0::2, 0], np.arange(0, 200, 2))
    assert np.isnan(log.position[1::2, 0]).all() and np.isnan(log.position[0::2, 2]).all()
    assert log.nonfinite == 0  # absent joints are not bad samples


def test_time_range_and_joint_selection(our_log):
    path, runs = our_log
    log = read_joint_log(path, start_s=5.0, end_s=7.5, joints=["joint_2"])
    assert len(log) == 250 and log.names == ["joint_2"]
    np.testing.assert_array_equal(log.position[:, 0], runs.position[0, 500:750, 1])
    np.testing.assert_array_equal(log.command[:, 0], runs.command[0, 500:750, 1])
    with pytest.raises(MissingJointError, match="joint 'elbow' is not in the log \\(it has: joint_1, joint_2\\)"):
        read_joint_log(path, joints=["elbow"])


def test_rosbag2_folder(tmp_path, our_log):
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "bag_0.mcap").write_bytes(our_log[0].read_bytes())
    (bag / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": {
        "version": 8, "storage_identifier": "mcap", "relative_file_paths": ["bag_0.mcap"]}}))
    log = read_joint_log(bag)
    np.testing.assert_array_equal(log.position, read_joint_log(our_log[0]).position)
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information:\n  version: [8\n  storage: mcap\n")
    with pytest.raises(LogError, match="metadata.yaml is not a rosbag2 description") as err:
        read_joint_log(bag)  # YAML's own message spans several lines: the project's is one
    assert "\n" not in str(err.value)
    (bag / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": {
        "version": 5, "storage_identifier": "sqlite3", "relative_file_paths": ["bag_0.db3"]}}))
    with pytest.raises(LogError, match="bag storage is 'sqlite3'; only mcap is read: convert it \\(ros2 bag convert"):
        read_joint_log(bag)  # Humble's default storage: said with the way out


def test_bad_files_raise_the_projects_errors(tmp_path, our_log):
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(LogError, match="empty file"):
        read_joint_log(empty)
    text = tmp_path / "notes.mcap"
    text.write_text("hello")
    with pytest.raises(NotMcapError, match="not an MCAP file"):
        read_joint_log(text)
    with pytest.raises(MissingTopicError, match="no messages on /arm/joint_states; the log's topics: "
                                                "/joint_command \\(sensor_msgs/msg/JointState\\)"):
        read_joint_log(our_log[0], joint_topic="/arm/joint_states")
    with pytest.raises(LogError, match="no such file"):
        read_joint_log(tmp_path / "missing.mcap")


def test_crc_failure_is_never_silent(tmp_path):
    # An uncompressed chunk makes the flipped byte land in message data, not in zstd framing.
    t = 10**18 + np.arange(300, dtype=np.int64) * 10_000_000
    path = tmp_path / "plain.mcap"
    from mcap.writer import CompressionType
    from mcap_ros2.writer import Writer

    from replay.mcap import msgdefs
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.NONE)
        s = w.register_msgdef(msgdefs.JOINT_STATE_TYPE, msgdefs.JOINT_STATE)
        for i, ti in enumerate(t):
            w.write_message("/joint_states", s, {"name": ["a"], "position": [float(i)], "velocity": [0.0],
                                                  "effort": [0.0]}, log_time=int(ti), publish_time=int(ti))
        w.finish()
    data = bytearray(path.read_bytes())
    at = data.index(np.float64(123.0).tobytes())
    data[at + 7] ^= 0x01  # 123.0 -> a different double
    bad = tmp_path / "flipped.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(CorruptLogError, match="fails its CRC check"):
        read_joint_log(bad)


def test_cut_off_recording_reads_complete_chunks_with_a_warning(tmp_path, our_log):
    path, runs = our_log
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    with pytest.warns(TruncatedLogWarning, match=r"cut off; read \d+ complete chunk\(s\)"):
        log = read_joint_log(cut)
    assert 0 < len(log) < 3000
    np.testing.assert_array_equal(log.position, runs.position[0, :len(log)])
    assert log.warnings and "%" in log.warnings[0]


def test_nonfinite_samples_are_counted_and_missing(tmp_path):
    t = 10**18 + np.arange(100, dtype=np.int64) * 10_000_000
    pos = [[math.nan if i == 10 else (math.inf if i == 20 else float(i))] for i in range(100)]
    path = tmp_path / "nan.mcap"
    write_foreign_log(path, t, [["a"]] * 100, pos, [[0.0]] * 100, [[1.0]] * 100, extra_topics=False)
    log = read_joint_log(path)
    assert log.nonfinite == 2
    assert np.isnan(log.position[[10, 20], 0]).all()  # inf is stored as NaN: missing


def test_foreign_writer_chunks_hold_schemas_and_channels(robot_log):
    # mcap_ros2 puts Schema and Channel records inside chunks; the scanner must find them there.
    from replay.mcap.scan import scan_mcap
    scan = scan_mcap(robot_log[0])
    assert {c.topic for c in scan.channels.values()} == {"/joint_states", "/rosout_text"}
    assert scan.chunks > 1 and not scan.truncated


def test_user_and_unknown_records_are_skipped_as_the_mcap_reader_does(tmp_path):
    """The MCAP spec reserves opcodes 0x80-0xFF for user records; readers skip them (and unknown ones)."""
    import struct

    from mcap.reader import make_reader
    from mcap.writer import Writer

    from replay.mcap import msgdefs
    from replay.mcap.cdr import JointStateLayout, encode_joint_states

    t = 10**18 + np.arange(400, dtype=np.int64) * 10_000_000
    pos = np.sin(np.arange(400) / 30.0)[:, None]
    payloads = encode_joint_states(JointStateLayout.build(["a"]), t, pos, pos * 0, pos * 0)
    path = tmp_path / "user-records.mcap"
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=4096, enable_data_crcs=False)
        w.start(profile="ros2")
        sid = w.register_schema(msgdefs.JOINT_STATE_TYPE, "ros2msg", msgdefs.JOINT_STATE.encode())
        cid = w.register_channel("/joint_states", "cdr", sid)
        for i, ti in enumerate(t):
            w.add_message(cid, log_time=int(ti), data=payloads[i].tobytes(), publish_time=int(ti))
            if i in (100, 250):  # between chunks: a user record and a record of a later spec version
                w.flush()
                for opcode, body in ((0x80, b"vendor extension"), (0x42, b"\x00" * 12)):
                    f.write(struct.pack("<BQ", opcode, len(body)) + body)
        w.finish()
    with open(path, "rb") as f:  # the mcap library's own reader accepts the file ...
        assert sum(1 for _ in make_reader(f).iter_messages()) == 400
    log = read_joint_log(path)  # ... and so do we, with every value
    np.testing.assert_array_equal(log.position, pos)
    np.testing.assert_array_equal(log.time_ns, t)


def _write_with_mcap_writer(path, channels, n, **writer_options):
    """``n`` JointState messages round-robin over ``channels`` [(topic, joints)], with the mcap library's Writer."""
    from mcap.writer import Writer

    from replay.mcap import msgdefs
    from replay.mcap.cdr import JointStateLayout, encode_joint_states

    rng = np.random.default_rng(4)
    t = 10**18 + np.arange(n, dtype=np.int64) * 1_000_000
    sent = []
    with open(path, "wb") as f:
        w = Writer(f, **writer_options)
        w.start(profile="ros2")
        sid = w.register_schema(msgdefs.JOINT_STATE_TYPE, "ros2msg", msgdefs.JOINT_STATE.encode())
        chans = [(w.register_channel(topic, "cdr", sid), JointStateLayout.build(joints)) for topic, joints in channels]
        for i, ti in enumerate(t):
            cid, layout = chans[i % len(chans)]
            values = rng.standard_normal((3, 1, len(layout.names)))
            sent.append((layout.names, values[:, 0]))
            w.add_message(cid, log_time=int(ti), data=encode_joint_states(layout, t[i:i + 1], *values)[0].tobytes(),
                          publish_time=int(ti))
        w.finish()
    return t, sent


def test_two_channels_on_one_topic_and_no_message_indexes(tmp_path):
    from mcap.writer import IndexType

    # Two channels on /joint_states with different joints; one file with message indexes, one without.
    for name, options in (("indexed", {}), ("unindexed", {"index_types": IndexType.CHUNK})):
        path = tmp_path / f"{name}.mcap"
        t, sent = _write_with_mcap_writer(path, [("/joint_states", ["a", "b"]), ("/joint_states", ["c", "a"])],
                                          3000, chunk_size=8192, **options)
        log = read_joint_log(path)
        assert log.names == ["a", "b", "c"] and log.decoded_bulk == 3000
        np.testing.assert_array_equal(log.time_ns, t)
        for i in (0, 1, 2, 2999):
            names, values = sent[i]
            for k, joint in enumerate(names):
                assert log.position[i, log.names.index(joint)] == values[0, k]
            assert np.isnan(log.position[i, [log.names.index(j) for j in "abc" if j not in names]]).all()
        general = read_joint_log(path, fast=False)
        np.testing.assert_array_equal(general.position, log.position)


def test_of_two_damaged_chunks_the_first_is_named(tmp_path):
    from mcap.reader import make_reader
    from mcap.writer import CompressionType

    path = tmp_path / "many.mcap"
    _write_with_mcap_writer(path, [("/joint_states", ["a", "b"])], 5000, chunk_size=16384,
                            compression=CompressionType.NONE)
    with open(path, "rb") as f:
        chunks = sorted(c.chunk_start_offset for c in make_reader(f).get_summary().chunk_indexes)
    data = bytearray(path.read_bytes())
    for k in (3, 7):
        data[chunks[k] + 200] ^= 0x01  # inside the chunk's records: its CRC no longer matches
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(CorruptLogError, match=f"chunk at byte {chunks[3]} fails its CRC check"):
        read_joint_log(bad)


def test_messages_a_little_out_of_order_are_sorted_and_a_clock_set_back_is_refused(cli, tmp_path):
    """Two messages swapped (10 ms) read in time order; log times set back 10 s at 30 s read as one signal of two
    interleaved spans and gave a normal log a fault verdict: now one line naming the file, the topic and where."""
    t = 10**18 + np.arange(5000, dtype=np.int64) * 10_000_000
    t[[100, 101]] = t[[101, 100]]
    pos = np.sin(np.arange(5000) / 100)[:, None]
    write_foreign_log(tmp_path / "swapped.mcap", t, [["a"]] * 5000, pos, pos, pos)
    log = read_joint_log(tmp_path / "swapped.mcap")
    assert np.all(np.diff(log.time_ns) > 0) and log.position[100, 0] == pos[101, 0]
    t = 10**18 + np.arange(5000, dtype=np.int64) * 10_000_000
    t[3000:] -= 10**10
    path = tmp_path / "set-back.mcap"
    write_foreign_log(path, t, [["a"]] * 5000, pos, pos, pos)
    said = "the log times of /joint_states go back 9.99 s at 29.99 s into the log"
    with pytest.raises(LogError, match=said):
        read_joint_log(path)
    described = cli("inspect", path, check_rc=0).stdout
    assert said in described and "to diagnose it" not in described  # inspect says what it could not read, and no
    # flags that would not read it either ...
    proc = cli("inspect", path, "--joint-topic", "/joint_states")  # ... unless asked to read it
    assert proc.returncode == 2 and proc.stderr.startswith(f"jointdiag inspect: error: {path}: {said}")
    assert proc.stderr.count("\n") == 1, proc.stderr


def test_a_gripper_the_command_topic_does_not_name_is_said_with_the_flag_that_reads_the_rest(cli, tmp_path):
    """/joint_states names a gripper that /joint_command does not: the command topic is no reference of that arm,
    and a model that needs one is told which joints both name (it was told the log lacks the topic)."""
    from robots import Topic, _Log

    t = 10**18 + np.arange(500, dtype=np.int64) * 10_000_000
    q = np.sin(np.arange(500) / 50)[:, None]
    log = _Log()
    log.joint_states("/joint_states", Topic(["joint_1", "gripper"], t, t, np.hstack([q, 0 * q]), 0 * q.repeat(2, 1),
                                            0 * q.repeat(2, 1)))
    log.joint_states("/joint_command", Topic(["joint_1"], t, t, q, 0 * q, 0 * q))
    path = tmp_path / "gripper.mcap"
    log.write(path)
    said = "/joint_command does not name gripper of /joint_states; keep the joints both have with --joint-names joint_1"
    assert f"(no reference: {said})" in cli("inspect", path, check_rc=0).stdout
    with pytest.raises(LogError, match="need the reference and command topic: " + said):
        require_signals(read_joint_log(path), MULTI_CHANNELS)
    assert read_joint_log(path, joints=["joint_1"]).reference_topic == "/joint_command"


def test_an_effort_missing_from_many_messages_is_warned_of(tmp_path):
    """Every other message with an empty effort array: the log reads (resampling interpolates over each hole), with
    a warning naming the joint and the share; a few such messages are no news, nor a long hole (a gap) or an effort
    missing throughout (which a model reading it refuses by name)."""
    t = 10**18 + np.arange(400, dtype=np.int64) * 10_000_000
    pos = [[0.01 * i, -0.01 * i] for i in range(400)]
    i = np.arange(400)
    for name, empty, warned in (("every-other", i % 2 == 0, True), ("every-50th", i % 50 == 0, False),
                                ("a-second", (i >= 100) & (i < 200), False), ("all", i >= 0, False)):
        path = tmp_path / f"{name}.mcap"
        write_foreign_log(path, t, [["a", "b"]] * 400, pos, pos, [[] if e else [1.0, 2.0] for e in empty])
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            log = read_joint_log(path)
        said = [str(w.message) for w in caught if issubclass(w.category, LogWarning)]
        assert log.effort is None if name == "all" else np.isnan(log.effort[empty]).all()
        assert said == ([f"{path}: its effort of a is missing from 50 % of the messages of /joint_states that carry "
                         "its position, in short holes: interpolated over, which the diagnosis reads"] if warned
                        else []), said


def test_a_message_naming_no_joint_is_a_hole_not_a_broken_log(cli, tmp_path):
    """Some drivers publish an empty JointState (no names, empty arrays) at start-up: the log reads, and
    inspects, with that message's row empty."""
    t = 10**18 + np.arange(100, dtype=np.int64) * 10_000_000
    names = [[]] + [["a", "b"]] * 99
    pos = [[]] + [[0.01 * i, -0.01 * i] for i in range(1, 100)]
    path = tmp_path / "empty-first.mcap"
    write_foreign_log(path, t, names, pos, [[]] + [[0.0, 0.0]] * 99, [[]] + [[1.0, 2.0]] * 99)
    for fast in (True, False):
        log = read_joint_log(path, fast=fast)
        assert log.names == ["a", "b"] and np.isnan(log.position[0]).all()
        np.testing.assert_allclose(log.position[1:, 0], 0.01 * np.arange(1, 100))
    proc = cli("inspect", path, check_rc=0)
    assert "Traceback" not in proc.stderr and "a, b" in proc.stdout.replace("'", ""), proc.stdout


def test_a_reference_whose_stamps_do_not_overlap_the_arms_is_said_so(tmp_path):
    """The follower's header stamps an hour behind its leader's: read by header stamps, the reference was
    "NaN throughout" and the refusal's fix was to leave the joint out; now it says the two do not overlap."""
    from robots import Topic, _Log

    t = 10**18 + np.arange(500, dtype=np.int64) * 10_000_000
    q = np.sin(np.arange(500) / 50)[:, None]
    log = _Log()
    log.joint_states("/follower/joint_states", Topic(["j1"], t, t - 3600 * 10**9, q, 0 * q, 0 * q))
    log.joint_states("/leader/joint_states", Topic(["j1"], t, t, q, 0 * q, None))
    path = tmp_path / "far.mcap"
    log.write(path)
    opts = dict(joint_topic="/follower/joint_states", reference_topic="/leader/joint_states")
    assert read_joint_log(path, **opts).reference is not None  # by log times they overlap
    with pytest.raises(LogError, match="the header stamps of /leader/joint_states and /follower/joint_states do not "
                                       "overlap \\(they start 3,600.0 s apart\\): read the other time"):
        read_joint_log(path, time_source="header", **opts)


def test_inspect_says_why_the_flags_it_would_suggest_do_not_read_the_log(cli, tmp_path):
    """A follower and its leader, the follower's log times set back 2 s at 30 s (written as they came): the
    auto-mapping stops at the choice of arm, and the flags it would suggest stop at the clock, which inspect did not
    say (and it suggested those flags)."""
    from robots import Topic, _Log

    t = 10**18 + np.arange(5000, dtype=np.int64) * 10_000_000
    q = np.sin(np.arange(5000) / 100)[:, None]
    back = t.copy()
    back[3000:] -= 2 * 10**9
    log = _Log()
    log.joint_states("/follower/joint_states", Topic(["j1"], back, t, q, 0 * q, 0 * q))
    log.joint_states("/leader/joint_states", Topic(["j1"], t - 30_000_000, t, q, 0 * q, None))
    path = tmp_path / "clock.mcap"
    log.write(path, by_time=False)
    out = cli("inspect", path, check_rc=0).stdout
    assert "no --joint-topic to choose" in out and "suggests the flags" not in out, out
    said = out.split("no arm chosen: ")[1].split("\n")[0]
    assert "; read with --joint-topic /follower/joint_states" in said and "to diagnose it" not in out, out
    assert said.endswith("the log times of /follower/joint_states go back 1.99 s at 29.99 s into the log (a clock set "
                         "back?): its samples before and after would interleave; read the other time (--time-source "
                         "log|header) or cut the log there"), said
