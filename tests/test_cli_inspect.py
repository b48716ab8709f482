import json

import numpy as np
from foreign import write_foreign_log


def test_inspect_text_and_json(cli, tmp_path):
    cli("simulate", "--out", tmp_path, "--faults", "F6", "--runs-per-fault", 1, "--duration", 5, "--onset", 2,
        check_rc=0)
    log = next(tmp_path.glob("F6-*.mcap"))
    text = cli("inspect", log, check_rc=0).stdout
    assert "/joint_states" in text and "sensor_msgs/msg/JointState" in text and "500 messages" in text
    assert "2.00 s  joint_1: F6 sensor offset" in text and "fault_id = F6" in text
    assert "to diagnose it: no flags needed" in text
    d = json.loads(cli("inspect", log, "--json", check_rc=0).stdout)
    (arm,) = d["arms"]
    assert arm["joints"] == ["joint_1"] and arm["samples"] == 500 and arm["rate_hz"] == 100.0
    assert arm["joint_topic"] == "/joint_states" and arm["reference_topic"] == "/joint_command"
    assert arm["signals"] == ["position", "velocity", "effort", "reference", "reference_velocity", "command"]
    assert arm["gaps"] == [] and d["metadata"]["jointdiag.run"]["onset_s"] == "2.0"
    assert [g["fault_id"] for g in d["ground_truth"]] == ["F10", "F6"]
    assert {j["topic"]: j["samples"] for j in d["joint_topics"]} == {"/joint_states": 500, "/joint_command": 500}
    assert d["flags"] == "" and d["counts_checked_against_summary"]


def test_a_topic_named_as_references_are_leads_its_arm(cli, tmp_path):
    """The reference topic leads, as its name says, though on this simulated log its positions trail the arm's by a
    sample (the arm "led" its command by 10 ms, and a log of two such arms got the flags to read each arm's command
    as the arm)."""
    cli("simulate", "--out", tmp_path, "--faults", "F10", "--runs-per-fault", 1, "--duration", 60, "--seed", 500,
        check_rc=0)
    d = json.loads(cli("inspect", next(tmp_path.glob("*.mcap")), "--json", check_rc=0).stdout)
    pairs = [(p["leader"], p["follower"]) for p in d["pairs"] if p["kind"] == "leader/follower"]
    assert pairs == [("/joint_command", "/joint_states")], d["pairs"]


def test_inspect_reports_gaps_and_jitter(cli, tmp_path):
    t = np.concatenate([np.arange(0, 2, 0.01), np.arange(2.5, 4, 0.01)])
    path = tmp_path / "gappy.mcap"
    write_foreign_log(path, (10**18 + t * 1e9).astype(np.int64), [["x"]] * len(t), np.zeros((len(t), 1)),
                      np.zeros((len(t), 1)), np.zeros((len(t), 1)))
    d = json.loads(cli("inspect", path, "--json", check_rc=0).stdout)
    (js,) = d["joint_topics"]
    assert len(js["gaps"]) == 1 and js["max_period_ms"] > 490 and len(d["arms"][0]["gaps"]) == 1
    assert js["period_jitter_ms"] < 0.01  # the steady periods' (the hole counted in it once: 26 ms)
    assert {t["topic"] for t in d["topics"]} == {"/joint_states", "/rosout_text"}


def test_inspect_bad_input(cli, tmp_path):
    (tmp_path / "empty.mcap").write_bytes(b"")
    for path, message in ((tmp_path / "empty.mcap", "empty file"), (tmp_path / "nope.mcap", "no such file")):
        proc = cli("inspect", path)
        assert proc.returncode == 2 and message in proc.stderr and proc.stderr.count("\n") == 1
        assert "Traceback" not in proc.stderr


def test_a_reader_that_stops_early_gets_no_traceback(cli, tmp_path):
    """`jointdiag inspect LOG --json | head -1`: the pipe closes before the output is written."""
    import subprocess
    import sys

    cli("simulate", "--out", tmp_path, "--faults", "F10", "--runs-per-fault", 1, "--duration", 5, check_rc=0)
    log = next(tmp_path.glob("*.mcap"))
    proc = subprocess.Popen([sys.executable, "-m", "diagnose.cli", "inspect", str(log), "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader is gone before jointdiag prints
    err = proc.stderr.read().decode()
    assert proc.wait() == 141 and "Traceback" not in err and "BrokenPipe" not in err, err


def test_a_grippers_own_topic_is_no_reference_and_a_reference_without_the_gripper_is_read_with_joint_names(cli,
                                                                                                          tmp_path):
    """A follower of 3 joints and a gripper, its leader of the 3 joints, and the gripper's own 10-Hz topic: the
    gripper topic (its one joint in step with the follower's gripper) was suggested as the arm's reference, and
    with --joint-topic given, the line omitted the --joint-names that reads the leader. Now the leader is
    suggested with the joints both name, and those flags read the log with its reference."""
    from robots import Topic, _Log

    t = 10**18 + np.arange(2000, dtype=np.int64) * 10_000_000
    q = np.stack([np.sin(np.arange(2000) / (40 + 9 * k)) for k in range(3)], 1)
    grip = 0.04 * (1 + np.sin(np.arange(2000) / 70))[:, None]
    arm = ["joint_1", "joint_2", "joint_3"]
    log = _Log()
    log.joint_states("/robot/follower/joint_states", Topic([*arm, "gripper"], t, t, np.hstack([q, grip]),
                                                           np.zeros((2000, 4)), np.zeros((2000, 4))))
    lead = np.vstack([q[3:], q[-3:]])  # the leader moves 30 ms first
    log.joint_states("/robot/leader/joint_states", Topic(arm, t, t, lead, np.zeros((2000, 3)), None))
    log.joint_states("/robot/gripper/joint_states", Topic(["gripper"], t[::10], t[::10], grip[::10], None, None))
    path = tmp_path / "teleop.mcap"
    log.write(path)
    d = json.loads(cli("inspect", path, "--json", check_rc=0).stdout)
    assert all(p["leader"] != "/robot/gripper/joint_states" for p in d["pairs"]), d["pairs"]
    wanted = ("--joint-topic /robot/follower/joint_states --reference-topic /robot/leader/joint_states "
              "--joint-names joint_1,joint_2,joint_3")
    assert d["flags"] == wanted, d["flags"]
    given = cli("inspect", path, "--joint-topic", "/robot/follower/joint_states", check_rc=0).stdout
    assert "--joint-names joint_1,joint_2,joint_3" in given.split("to diagnose it:")[1], given
    read = json.loads(cli("inspect", path, "--json", *wanted.split(), check_rc=0).stdout)
    assert read["arms"][0]["reference_topic"] == "/robot/leader/joint_states" and read["arms"][0]["joints"] == arm
