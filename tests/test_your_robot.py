"""The README's "Your robot" workflow through the CLI, on a teleoperated fixture robot (a leader arm as
reference, no controller command, 50 Hz with jitter and holes, a gripper): a model of the signals the
robot logs, calibration on a few normal logs, then replay and batch, with reading faults injected."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import polars as pl
import pytest
import torch

from conftest import run_cli
from diagnose import Diagnoser, RunDiagnosis
from diagnose.diagnosis import format_run
from replay import NO_VERDICT, NORMAL_CLASS, UNKNOWN_CLASS, class_index
from robots import ARM_JOINTS, Fault, write_jtc_bag, write_teleop_log
from rrd import read_rrd

LEFT, LEFT_LEAD = "/robot/arm_left_follow/joint_states", "/robot/arm_left_lead/joint_states"
RIGHT = "/robot/arm_right_follow/joint_states"
MAP = ["--joint-topic", LEFT, "--reference-topic", LEFT_LEAD, "--joint-names", ",".join(ARM_JOINTS)]
SIGNALS = "position,velocity,effort,reference"
FAULTS = (Fault("frozen", "elbow", 14.0), Fault("zeroed", "wrist_angle", 17.5), Fault("offset", "shoulder", 21.0, 0.05))


@pytest.fixture(scope="module")
def teleop_model(tmp_path_factory):
    root = tmp_path_factory.mktemp("teleop-model")
    run_cli("simulate", "--out", root / "sim", "--randomize", "--arms", 3, "--rate", 50, "--duration", 20,
        "--runs-per-fault", 3, "--faults", "F1,F6,F8,F9,F10", "--seed", 4, check_rc=0)
    proc = run_cli("train", root / "sim", "--signals", SIGNALS, "--model", "mlp", "--epochs", 4, "--window", 100,
               "--stride", 25, "--out", root / "teleop.pt", check_rc=0)
    assert f"reads {SIGNALS};" in proc.stdout
    return root / "teleop.pt"


@pytest.fixture(scope="module")
def robot(tmp_path_factory):
    """One rig's logs: 3 of normal operation to calibrate on, 4 more held out, and 3 with a reading fault."""
    root = tmp_path_factory.mktemp("robot")
    for k in range(3):
        write_teleop_log(root / "normal" / f"cal{k}.mcap", duration_s=80.0, sides=("left",), seed=20 + k)
    for k in range(4):
        write_teleop_log(root / "today" / f"normal{k}.mcap", duration_s=30.0, sides=("left",), seed=30 + k)
    for k, fault in enumerate(FAULTS):
        write_teleop_log(root / "today" / f"{fault.kind}.mcap", duration_s=30.0, sides=("left",), seed=40 + k,
                         fault=("left", fault))
    return root


@pytest.fixture(scope="module")
def calibrated(teleop_model, robot):
    out = robot / "left-arm.pt"
    proc = run_cli("calibrate", teleop_model, robot / "normal", "--out", out, *MAP, check_rc=0)
    assert f"3 log(s) of {', '.join(ARM_JOINTS)}" in proc.stdout
    assert ", sensor signature " in proc.stdout  # an arm of several joints has the third detector
    assert ", reading's noise " in proc.stdout  # and every model that reads the position the reading's noise
    return out


def test_the_checkpoint_records_the_signals_it_reads(teleop_model, calibrated):
    meta = json.loads(torch.load(teleop_model, weights_only=True)["meta"])
    assert meta["signals"] == SIGNALS.split(",") and "command" not in " ".join(meta["channels"])
    cal = Diagnoser.load(calibrated)
    assert cal.signals == SIGNALS.split(",") and cal.preprocess.robot.joints == len(ARM_JOINTS)
    assert "tracking_residual" in cal.preprocess.input_channels
    assert cal.health.signature_threshold > 0 and cal.health.signature_long_threshold > 0
    assert cal.health.noise_threshold > 0 and cal.calibration["noise_threshold"] == cal.health.noise_threshold
    assert cal.preprocess.window_channels[-4:] == ("sensor_signature", "sensor_signature_long", "sensor_gain_share",
                                                   "sensor_offset_evidence")


def test_batch_no_false_alarm_and_each_fault_on_its_joint_within_a_second(cli, calibrated, robot, tmp_path):
    out = tmp_path / "report"
    s = json.loads(cli("batch", robot / "today", "--model", calibrated, "--out", out, "--json", *MAP,
                       check_rc=0).stdout)
    assert s["errors"] == 0
    runs = pl.read_parquet(out / "runs.parquet").with_columns(name=pl.col("file").str.split("/").list.last())
    normal = runs.filter(pl.col("name").str.starts_with("normal"))
    assert normal.height == 4 and normal["first_alarm_s"].null_count() == 4, normal
    windows = pl.read_parquet(out / "windows.parquet")
    for fault in FAULTS:
        row = runs.filter(pl.col("name") == f"{fault.kind}.mcap").row(0, named=True)
        assert row["first_alarm_joint"] == fault.joint, (fault, row)
        assert fault.onset_s <= row["first_alarm_s"] <= fault.onset_s + 1.0, (fault, row)
        alarms = windows.filter((pl.col("file") == row["file"]) & (pl.col("verdict") != "F10"))
        assert set(alarms["joint"]) == {fault.joint}, (fault, alarms)  # the other joints stay normal


def test_replay_of_a_faulty_log(cli, calibrated, robot, tmp_path):
    fault = FAULTS[0]
    proc = cli("replay", robot / "today" / f"{fault.kind}.mcap", "--model", calibrated, "--save",
               tmp_path / "r.rrd", "--json", *MAP, check_rc=0)
    summary = json.loads(proc.stdout.split("\nsaved")[0])["summary"]
    verdicts = {j["joint"]: j["verdict"] for j in summary["per_joint"]}
    assert verdicts.pop(fault.joint) != "F10" and set(verdicts.values()) == {"F10"}, summary
    assert (tmp_path / "r.rrd").stat().st_size > 0
    assert "warning" not in proc.stderr  # calibrated
    # read with the gripper, the calibrated joints are named with the flag that reads them (it said "calibrate")
    proc = cli("replay", robot / "today" / f"{fault.kind}.mcap", "--model", calibrated, *MAP[:4])
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.rstrip().endswith(f"read those with --joint-names {','.join(ARM_JOINTS)}"), proc.stderr
    # read by the header stamps, a model calibrated by log times says so (two normal logs came out unknown)
    log = robot / "today" / "normal0.mcap"
    proc = cli("replay", log, "--model", calibrated, *MAP, "--time-source", "header", "--save", tmp_path / "h.rrd",
               check_rc=0)
    assert (f"warning: {log}: read by its header stamps; the model was calibrated on logs read by their log times: "
            "read it so (--time-source log)") in proc.stderr, proc.stderr


def test_noise_bursts_on_a_reading_are_an_unknown_fault_on_its_joint_alone(cli, calibrated, tmp_path):
    """None of the ten changes a reading's noise: bursts on one follower joint (0.2 s of every second, ten times the
    encoder's noise) are flagged within a second of their onset, on that joint, as an unknown fault."""
    fault = Fault("bursts", "forearm_roll", 12.0, 0.02)
    log = write_teleop_log(tmp_path / "bursts.mcap", duration_s=30.0, sides=("left",), seed=77,
                           fault=("left", fault)).path
    summary = json.loads(cli("replay", log, "--model", calibrated, "--save", tmp_path / "b.rrd", "--json", *MAP,
                             check_rc=0).stdout.split("\nsaved")[0])["summary"]
    verdicts = {j["joint"]: j for j in summary["per_joint"]}
    mine = verdicts.pop(fault.joint)
    assert mine["verdict"] == "unknown" and fault.onset_s <= mine["first_fault_s"] <= fault.onset_s + 1.0, mine
    assert {j["verdict"] for j in verdicts.values()} == {"F10"}, verdicts


def test_windows_across_a_hole_get_no_verdict(cli, calibrated, robot, tmp_path):
    """The log's 90 ms holes are gaps at 50 Hz: a window that touches one is not judged (the health check's
    thresholds were set on whole windows) in the replay's rows, the batch's tables and the recording."""
    log = robot / "today" / "normal0.mcap"  # holes at 4.0, 9.5 and 15.2 s (write_teleop_log's default)
    rep = json.loads(cli("replay", log, "--model", calibrated, "--save", tmp_path / "n.rrd", "--json", *MAP,
                         check_rc=0).stdout.split("\nsaved")[0])
    rows = pl.DataFrame(rep["windows"])
    holes = pl.any_horizontal([(pl.col("start_s") <= a + 0.1) & (pl.col("end_s") >= a - 0.02)
                               for a in (4.0, 9.5, 15.2)])
    across, whole = rows.filter(holes), rows.filter(~holes)
    assert across.height and across["verdict"].null_count() == across["health"].null_count() == across.height
    assert whole["verdict"].null_count() == 0 and whole["health"].null_count() == 0
    per_joint = rep["summary"]["per_joint"]
    assert {j["verdict"] for j in per_joint} == {"F10"}
    assert sum(j["no_verdict_windows"] for j in per_joint) == across.height
    text = cli("replay", log, "--model", calibrated, "--save", tmp_path / "t.rrd", *MAP, check_rc=0).stdout
    assert f"windows ({across.height // len(ARM_JOINTS)} touch a gap in the log: no verdict)" in text, text
    cli("batch", log, "--model", calibrated, "--out", tmp_path / "report", *MAP, check_rc=0)
    table = pl.read_parquet(tmp_path / "report" / "windows.parquet")
    assert table["verdict"].null_count() == table["class_id"].null_count() == across.height
    _, ents = read_rrd(tmp_path / "n.rrd")
    lane = [s[0] for s in ents["/joints/elbow/verdict"]["StateChange:state"] if s]
    assert lane[:3] == ["F10 normal", "no verdict", "F10 normal"] and lane.count("no verdict") == 3  # one a hole


def test_a_fault_must_hold_three_judged_windows():
    """The run verdict's majority skips the windows without a verdict: one flagged window after a hole is
    not a fault, three judged ones in a row across a hole are."""
    n, u, gap = NORMAL_CLASS, UNKNOWN_CLASS, NO_VERDICT
    lone = [n, n, gap, gap, gap, u, n, n, n]
    held = [n, n, u, gap, gap, u, u, n, n]
    verdict = np.array([lone, held]).T
    w = len(verdict)
    run = RunDiagnosis(Path("r.mcap"), "r", ["a", "b"], 50.0, 10.0, np.arange(w), np.arange(w) + 4.0,
                       np.full((w, 2, 10), 0.1), np.ones((w, 2)), verdict, 1.0, np.full((w, 2), -1),
                       np.zeros((w, 2), bool), np.full(w, np.nan))
    joints = run.summary()["per_joint"]
    assert [j["verdict"] for j in joints] == ["F10", "unknown"]
    text = format_run(run.summary())
    assert "b: unknown fault" in text and "unknown unknown" not in text, text
    assert [j["no_verdict_windows"] for j in joints] == [3, 2] and joints[0]["first_fault_s"] == 9.0
    assert (run.smoothed()[verdict == gap] == gap).all()


def test_the_echo_of_a_faults_onset_on_the_other_joints_is_no_fault_of_theirs():
    """A fault's onset shakes the arm: the other joints' fault windows that end within one and a half window
    lengths of its start, while it stays, are its echo and give them no verdict; a later fault of theirs does.
    Of two joints flagged together by one kick, the one that stays is the fault."""
    n, f6, f7 = NORMAL_CLASS, class_index("F6"), class_index("F7")
    w = 30
    verdict = np.full((w, 4), n)
    verdict[5:, 2] = f6  # c: the fault, from window 5 on
    verdict[5:10, 0] = f7  # a: shaken by its onset, for 5 windows (ending 13 s, its onset window's end 9 s + 4)
    verdict[5:8, 1] = f7  # b: shaken too ...
    verdict[20:26, 1] = f7  # ... and faulty of its own later
    verdict[5:10, 3] = f6  # d: flagged with c, and for longer than c's own first windows below
    run = RunDiagnosis(Path("r.mcap"), "r", ["a", "b", "c", "d"], 50.0, 34.0, np.arange(w), np.arange(w) + 4.0,
                       np.full((w, 4, 10), 0.1), np.ones((w, 4)), verdict, 1.0, np.full((w, 4), -1),
                       np.zeros((w, 4), bool), np.full(w, np.nan))
    joints = run.summary()["per_joint"]
    assert [j["verdict"] for j in joints] == ["F10", "F7", "F6", "F10"]
    assert joints[0]["fault_windows"] > 0 and joints[0]["first_fault_s"] == 9.0  # the alarms are still shown
    verdict[:, 2] = n  # with c gone, a and d were flagged together by one kick: d stays longer, d is the fault
    verdict[5:9, 0] = f7
    verdict[9, 0] = n
    run = replace(run, verdict=verdict)
    assert [j["verdict"] for j in run.summary()["per_joint"]] == ["F10", "F7", "F10", "F6"]


def test_a_runs_first_alarm_is_on_its_faulty_joint_where_one_window_flags_several():
    """A fault's first window may flag the joints it shakes too: the batch row's first alarm goes to the joint the
    run's verdict names, and replay says of a joint flagged but never held that it has no fault."""
    from diagnose.batch.analyse import _fill
    from diagnose.batch.parts import WINDOW_SCHEMA

    n, f6 = NORMAL_CLASS, class_index("F6")
    w = 30
    verdict = np.full((w, 3), n)
    verdict[5:, 2] = f6  # c: the fault, from window 5 on
    verdict[5:7, 0] = verdict[5:7, 1] = f6  # a and b: flagged in the same windows, not held
    run = RunDiagnosis(Path("r.mcap"), "r", ["a", "b", "c"], 50.0, 34.0, np.arange(w), np.arange(w) + 4.0,
                       np.full((w, 3, 10), 0.1), np.ones((w, 3)), verdict, 1.0, np.full((w, 3), -1),
                       np.zeros((w, 3), bool), np.full(w, np.nan))
    row: dict = {}
    _fill(row, {k: [] for k in WINDOW_SCHEMA}, run)
    assert row["verdict"] == "F6" and row["fault_joint"] == "c" and row["first_fault_s"] == [9.0, 9.0, 9.0]
    assert row["first_alarm_joint"] == "c" and row["first_alarm_s"] == 9.0
    text = format_run(run.summary())
    assert "a: F10 normal, a window flagged at 9.00 s but no fault held" in text, text
    assert "c: F6 sensor offset, first fault verdict at 9.00 s" in text, text


def test_an_uncalibrated_model_of_many_arms_is_a_warning(cli, teleop_model, tmp_path):
    """Its pooled normal part is no robot's: every verb that diagnoses logs says so, in one line, and goes on."""
    cli("simulate", "--out", tmp_path / "sim", "--rate", 50, "--duration", 10, "--runs-per-fault", 1,
        "--faults", "F10", check_rc=0)
    log = next((tmp_path / "sim").glob("*.mcap"))
    for verb in (["replay", log, "--model", teleop_model, "--save", tmp_path / "r.rrd"],
                 ["batch", log, "--model", teleop_model, "--out", tmp_path / "report"],
                 ["evaluate", teleop_model, log]):
        proc = cli(*verb, check_rc=0)
        warning = [line for line in proc.stderr.splitlines() if "warning" in line]
        assert len(warning) == 1 and "Traceback" not in proc.stderr, proc.stderr
        assert warning[0].startswith(f"jointdiag {verb[0]}: warning: {teleop_model} was trained on 3 arms and is "
                                     "not calibrated") and f"jointdiag calibrate {teleop_model}" in warning[0]


def test_a_model_that_needs_a_command_says_which_would_read_the_log(cli, robot, tmp_path, tmp_path_factory):
    root = tmp_path_factory.mktemp("full")
    cli("simulate", "--out", root / "sim", "--rate", 50, "--duration", 8, "--runs-per-fault", 3,
        "--faults", "F3,F10", check_rc=0)
    cli("train", root / "sim", "--model", "mlp", "--epochs", 1, "--window", 100, "--stride", 25,
        "--out", root / "full.pt", check_rc=0)
    proc = cli("replay", robot / "today" / "normal0.mcap", "--model", root / "full.pt", "--save",
               tmp_path / "x.rrd", *MAP)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert "need command" in proc.stderr and f"a model trained with --signals {SIGNALS} would read it" in proc.stderr
    assert not (tmp_path / "x.rrd").exists()


@pytest.mark.parametrize("signals, message", [("position,torque", "unknown signal 'torque'"),
                                              ("velocity,effort", "must include position")])
def test_bad_signals_are_one_line(cli, robot, tmp_path, signals, message):
    proc = cli("train", robot / "normal", "--signals", signals, "--out", tmp_path / "m.pt")
    assert proc.returncode == 2 and message in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
    assert not (tmp_path / "m.pt").exists()


def test_amperes_for_effort_are_calibrated_away(cli, teleop_model, tmp_path):
    """A UR arm under a position-commanding JTC: its /joint_states effort is motor current (A), and the
    controller state has no output effort. Calibrated on three bags, a fourth reads normal throughout."""
    bags = [write_jtc_bag(tmp_path / "cal" / f"ur{k}", "humble", output_effort=False, duration_s=70.0,
                          rate_hz=50.0, seed=50 + k).path for k in range(3)]
    held = write_jtc_bag(tmp_path / "ur-today", "humble", output_effort=False, duration_s=40.0, rate_hz=50.0,
                         seed=60).path
    out = tmp_path / "ur.pt"
    cli("calibrate", teleop_model, *bags, "--out", out, check_rc=0)
    cal = Diagnoser.load(out)
    assert cal.preprocess.robot.torque.target == "effort"  # the model of the current, in the robot's unit
    rep = json.loads(cli("replay", held, "--model", out, "--save", tmp_path / "ur.rrd", "--json", check_rc=0)
                     .stdout.split("\nsaved")[0])
    assert {j["verdict"] for j in rep["summary"]["per_joint"]} == {"F10"}
    health = np.array([w["health"] for w in rep["windows"]], float)
    # scored, and (but for a stray window the run verdict's vote outweighs) below the threshold
    assert len(health) and np.isfinite(health).all() and np.mean(health > 1.0) < 0.01


def test_calibrating_two_arms_at_once_is_one_line(cli, teleop_model, tmp_path):
    logs = [write_teleop_log(tmp_path / "rig" / f"dual{k}.mcap", duration_s=20.0, seed=70 + k).path for k in range(2)]
    out = tmp_path / "both.pt"
    proc = cli("calibrate", teleop_model, *logs, "--out", out, "--joint-topic", "/robot/*_follow/joint_states",
               "--reference-topic", "/robot/*_lead/joint_states", "--joint-names", ",".join(ARM_JOINTS))
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert "calibrate one arm at a time: choose it with --joint-topic" in proc.stderr and "Traceback" not in proc.stderr
    assert not out.exists() and not list(tmp_path.glob("*.part"))



def test_a_calibration_log_with_one_joints_reading_faulty_is_refused(cli, teleop_model, robot, tmp_path):
    """A wrist reading 0 for two thirds of one of three logs: the robot model fitted on all three absorbed it
    (calibrated, "100 % of held-out windows read normal", thresholds ten times the normal logs' own); each log is
    now judged under the other logs' robot model."""
    faulty = write_teleop_log(tmp_path / "bad" / "wrist.mcap", duration_s=80.0, sides=("left",), seed=22,
                              fault=("left", Fault("zeroed", "wrist_angle", 27.0))).path
    out = tmp_path / "robot.pt"
    proc = cli("calibrate", teleop_model, *sorted((robot / "normal").glob("*.mcap"))[:2], faulty, "--out", out, *MAP)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert f"{faulty}: " in proc.stderr, proc.stderr
    assert "of its windows of wrist_angle are unlike the other logs' normal" in proc.stderr
    assert not out.exists()
    # from 56 s of 80 (under half its windows) it was taken without a word, and the model read that fault normal
    later = write_teleop_log(tmp_path / "bad" / "late.mcap", duration_s=80.0, sides=("left",), seed=22,
                             fault=("left", Fault("zeroed", "wrist_angle", 56.0))).path
    proc = cli("calibrate", teleop_model, *sorted((robot / "normal").glob("*.mcap"))[:2], later, "--out", out, *MAP,
               check_rc=0)
    assert proc.stderr.startswith(f"jointdiag calibrate: warning: {later}: ") and proc.stderr.count("\n") == 1
    assert "of its windows of wrist_angle are unlike the other logs' normal operation: if it holds a fault" \
        in proc.stderr, proc.stderr


def test_the_other_arm_of_the_rig_is_warned_of(cli, calibrated, robot, tmp_path):
    """The right arm names its joints as the left, on which the model was calibrated: the joint check lets it
    through (it was used silently); replay and evaluate warn in one line, batch keeps the warning in the row."""
    log = write_teleop_log(tmp_path / "right.mcap", duration_s=20.0, sides=("right",), seed=81).path
    right = ["--joint-topic", "/robot/arm_right_follow/joint_states", "--reference-topic",
             "/robot/arm_right_lead/joint_states", "--joint-names", ",".join(ARM_JOINTS)]
    note = f"its arm is {RIGHT}; the model was calibrated on {LEFT}, whose normal need not be this arm's"
    proc = cli("replay", log, "--model", calibrated, "--save", tmp_path / "r.rrd", *right, check_rc=0)
    warning = [line for line in proc.stderr.splitlines() if "warning" in line]
    assert warning == [f"jointdiag replay: warning: {log}: {note}: calibrate it on this arm's normal logs "
                       "(jointdiag calibrate)"], proc.stderr
    proc = cli("evaluate", calibrated, log, *right)  # before it finds no ground truth to score against
    assert f"evaluate: warning: {log}: {note}" in proc.stderr, proc.stderr
    s = json.loads(cli("batch", log, "--model", calibrated, "--out", tmp_path / "b", "--json", *right,
                       check_rc=0).stdout)
    assert s["ok"] == 1 and len(s["warning_messages"]) == 1 and note in s["warning_messages"][0], s
    # Both arms of one log in a batch: the warning is the right arm's row's, not the left's.
    both = write_teleop_log(tmp_path / "both.mcap", duration_s=20.0, seed=82).path
    two = ["--joint-topic", f"{LEFT},{RIGHT}", "--reference-topic", f"{LEFT_LEAD},/robot/arm_right_lead/joint_states",
           "--joint-names", ",".join(ARM_JOINTS)]
    for extra in ([], ["--rrd"]):
        out = tmp_path / f"b2{len(extra)}"
        cli("batch", both, "--model", calibrated, "--out", out, *two, *extra, check_rc=0)
        rows = pl.read_parquet(out / "runs.parquet")
        messages = dict(zip(rows["topic"], rows["message"]))
        assert messages[LEFT] is None and note in messages[RIGHT], messages
    left = cli("replay", robot / "today" / "normal0.mcap", "--model", calibrated, "--save", tmp_path / "l.rrd", *MAP,
               check_rc=0)
    assert "warning" not in left.stderr  # its own arm
