"""`jointdiag calibrate`: a model fitted to another arm from its normal logs, through the CLI."""

import json
import os
from pathlib import Path

import numpy as np
import pytest
import torch

from diagnose import Diagnoser, TrainConfig, fit_on_windows, load_windows
from replay import ArmParams, SimulationConfig, draw_arms, file_hash, get_fault, simulate_folder

FAULT_IDS = ("F1", "F3", "F6", "F8", "F9", "F10")
HEAVY = ArmParams.uniform(1, mass=2.6)  # a link 30 % heavier than the training arm's


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("calib")
    simulate_folder(root / "train", [get_fault(f) for f in FAULT_IDS], 4, SimulationConfig(duration_s=16.0),
                    seed=3, progress=False)
    res = fit_on_windows(load_windows(root / "train", "multi", 216, 40, progress=False), "resnet", "multi",
                         train_cfg=TrainConfig(epochs=8, seed=0), progress=False)
    res.attach_maps()
    model = root / "model.pt"
    res.diagnoser.save(model)
    heavy = SimulationConfig(duration_s=60.0, arm=HEAVY)
    normal = simulate_folder(root / "heavy-normal", [get_fault("F10")], 3, heavy, seed=71, progress=False).files
    test = simulate_folder(root / "heavy-test", [get_fault(f) for f in FAULT_IDS], 2,
                           SimulationConfig(duration_s=16.0, arm=HEAVY), seed=72, progress=False).files
    return root, model, normal, test


def test_calibrated_model_reads_the_heavier_arm_at_least_as_well(cli, setup, tmp_path):
    root, model, normal, test = setup
    out = tmp_path / "heavy.pt"
    umask = os.umask(0o022)  # the usual one, which the command inherits
    try:
        proc = cli("calibrate", model, *normal, "--out", out, check_rc=0)
    finally:
        os.umask(umask)
    assert "calibrated" in proc.stdout and f"saved {out}" in proc.stdout
    assert out.stat().st_mode & 0o777 == 0o644  # as any new file (not a temporary file's private 0600)
    blob = torch.load(out, weights_only=True)  # loads without unpickling anything
    base = torch.load(model, weights_only=True)
    for k, v in base["tensors"].items():  # the network is kept, weight for weight
        if k.startswith("net."):
            assert torch.equal(v, blob["tensors"][k]), k
    cal = Diagnoser.load(out)
    assert cal.calibration["hashes"] == [file_hash(f) for f in sorted(normal)]
    least = cal.calibration["least_normal_log"]  # each normal log judged on the others: far from refused
    assert least["file"] in map(str, normal) and least["share"] < least["limit"] / 2
    said = "no window flagged" if least["share"] == 0 else \
        f"{Path(least['file']).name}: {100 * least['share']:.1f} % of joint_1's windows flagged"
    assert said in proc.stdout, proc.stdout
    assert cal.calibration["joints"] == ["joint_1"] and cal.identity != Diagnoser.load(model).identity
    before = json.loads(cli("evaluate", model, *test, "--json", check_rc=0).stdout)
    after = json.loads(cli("evaluate", out, *test, "--json", check_rc=0).stdout)
    # uncalibrated, every normal window of the heavier arm reads as a fault; calibrated, it is read
    assert after["health"]["normal_windows_false_alarms"] < 0.05 < before["health"]["normal_windows_false_alarms"]
    assert after["accuracy"] > before["accuracy"] + 0.1 and after["accuracy"] > 0.7
    assert after["network_accuracy"] >= before["network_accuracy"]
    # the calibrated checkpoint is a model like any other: replay takes it
    rep = json.loads(cli("replay", test[0], "--model", out, "--save", tmp_path / "r.rrd", "--json", check_rc=0)
                     .stdout.split("\nsaved")[0])
    assert rep["summary"]["per_joint"][0]["joint"] == "joint_1"
    # a log of another simulated arm, on the same topic, is warned of by its metadata's arm_id
    other = simulate_folder(tmp_path / "other", [get_fault("F10")], 1, SimulationConfig(duration_s=16.0), seed=73,
                            arms=draw_arms(1, 1, 7), progress=False).files[0]
    proc = cli("batch", other, "--model", out, "--out", tmp_path / "b", check_rc=0)
    assert f"warning: {other}: its arm is /joint_states (arm-" in proc.stdout, proc.stdout


@pytest.mark.parametrize("case", ["too-little", "faulty", "too-coarse", "nan-effort", "other-robot", "other-joints",
                                  "out-is-a-folder", "bad-rate"])
def test_bad_calibration_input_one_line_exit_2_nothing_written(cli, setup, tmp_path, case):
    root, model, normal, test = setup
    if case == "too-little":
        logs = simulate_folder(tmp_path / "short", [get_fault("F10")], 1, SimulationConfig(duration_s=20.0, arm=HEAVY),
                               progress=False).files
        args, msg = [*logs], "too little normal operation"
    elif case == "faulty":
        args, msg = [normal[0], test[1]], "calibrate on logs of normal operation only"
    elif case == "too-coarse":
        logs = simulate_folder(tmp_path / "slow", [get_fault("F10")], 1,
                               SimulationConfig(duration_s=20.0, rate_hz=40.0, arm=HEAVY), progress=False).files
        args, msg = [*logs], "too coarse to resample"
    elif case == "nan-effort":  # once a traceback alone, and silently counted among good logs
        from robots import rewrite_joint_states
        dead = rewrite_joint_states(normal[0], tmp_path / "dead.mcap", topic="/joint_states",
                                    edit=lambda t, names, pos, vel, eff: (pos, vel, np.full_like(eff, np.nan)))
        args, msg = [dead, *normal[1:]], f"{dead}: its effort of joint_1 is NaN throughout"
    elif case == "other-robot":  # another simulated arm's normal log, which the health check let through
        arm = draw_arms(1, 1, 7)[0]
        other = simulate_folder(tmp_path / "other", [get_fault("F10")], 1, SimulationConfig(duration_s=60.0),
                                seed=73, arms=[arm], progress=False).files
        args, msg = [*normal, *other], f"{other[0]}: its robot is {arm.arm_id}"
    elif case == "other-joints":
        other = simulate_folder(tmp_path / "three", [get_fault("F10")], 1, SimulationConfig(duration_s=60.0, joints=3),
                                progress=False).files
        args, msg = [*normal, *other], f"{other[0]}: its joints are joint_1,joint_2,joint_3, the first log's joint_1"
    elif case == "out-is-a-folder":
        (tmp_path / "robot.pt").mkdir()
        args, msg = [*normal], "robot.pt: is a folder; give a file name"
    else:
        args, msg = [*normal, "--false-alarms-per-hour", "-1"], "must be > 0"
    out = tmp_path / "robot.pt"
    proc = cli("calibrate", model, *args, "--out", out)
    assert proc.returncode == 2 and msg in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
    assert (out.is_dir() and not any(out.iterdir())) if case == "out-is-a-folder" else not out.exists()
    assert not list(tmp_path.glob("*.part")) and not list(tmp_path.glob(".*.part"))


def test_evaluate_refuses_what_replay_refuses_of_a_calibrated_model(cli, setup, tmp_path):
    """Another robot's joints or a log too coarse to resample: one line naming the log, exit 2, from every verb
    that diagnoses logs (evaluate once scored them anyway)."""
    root, model, normal, test = setup
    out = tmp_path / "heavy.pt"
    cli("calibrate", model, *normal, "--out", out, check_rc=0)
    for case, config, msg in (("three-joints", SimulationConfig(duration_s=10.0, joints=3), "calibrated for the joints"),
                              ("slow", SimulationConfig(duration_s=10.0, rate_hz=40.0, arm=HEAVY), "too coarse")):
        log = simulate_folder(tmp_path / case, [get_fault("F10")], 1, config, progress=False).files[0]
        for verb in (["evaluate", out, log, "--json"], ["replay", log, "--model", out, "--save", tmp_path / "r.rrd"]):
            proc = cli(*verb)
            assert proc.returncode == 2 and msg in proc.stderr and str(log) in proc.stderr, (verb, proc.stderr)
            assert proc.stderr.count("\n") == 1 and not proc.stdout and not (tmp_path / "r.rrd").exists()
    three = next((tmp_path / "three-joints").glob("*.mcap"))  # and the model of one arm, uncalibrated, as it is
    for verb in (["evaluate", model, three, "--json"], ["replay", three, "--model", model, "--save", tmp_path / "r.rrd"]):
        proc = cli(*verb)
        assert proc.returncode == 2 and f"{three}: the model has a robot model of a 1-joint arm" in proc.stderr, proc.stderr
        assert proc.stderr.count("\n") == 1 and not proc.stdout


def test_the_summary_says_what_calibration_logs_with_missing_efforts_or_another_rate_gave(cli, setup, tmp_path):
    """A log whose effort is missing (NaN) for 10 s calibrates on the rest, and the summary says what the usable
    windows cover; logs without gaps or missing values get no such remark; a log at half the model's rate is
    resampled to it, and the summary says so."""
    from robots import rewrite_joint_states

    root, model, normal, _ = setup

    def hole(t, names, pos, vel, eff):
        eff = eff.copy()
        eff[(t >= 20.0) & (t < 30.0)] = np.nan
        return pos, vel, eff

    holed = rewrite_joint_states(normal[0], tmp_path / "holed.mcap", topic="/joint_states", edit=hole)
    proc = cli("calibrate", model, holed, *normal[1:], "--out", tmp_path / "holed.pt", check_rc=0)
    said = proc.stdout.split("min of normal operation (about ")
    assert proc.stdout.startswith("calibrated") and len(said) == 2, proc.stdout
    usable = float(said[1].split(" min of it clear of gaps and missing values)")[0])
    assert 2.6 < usable < 2.85  # 3 min, less the 10 s and the windows across them (2.16 s each side)
    proc = cli("calibrate", model, *normal, "--out", tmp_path / "whole.pt", check_rc=0)
    assert "min of normal operation, " in proc.stdout and "clear of gaps" not in proc.stdout
    slower = simulate_folder(tmp_path / "slower", [get_fault("F10")], 1,
                             SimulationConfig(duration_s=60.0, rate_hz=50.0, arm=HEAVY), seed=74, progress=False).files
    proc = cli("calibrate", model, *normal, *slower, "--out", tmp_path / "mixed.pt", check_rc=0)
    assert "(1 of 4 log(s) resampled to the model's 100 Hz from 50 Hz)" in proc.stdout, proc.stdout


def test_a_log_at_half_the_models_rate_reads_its_noise_as_the_models_own_rate_does(cli, setup, tmp_path):
    """A 50 Hz log on the model's 100 Hz grid: every other sample is an interpolation, whose second difference is
    near nil. The reading's noise is read at the log's own samples, so calibration on 50 Hz logs sets about the
    threshold 100 Hz logs of the same arm set (it came out ten times as high), and a model calibrated at 100 Hz does
    not call half the windows of a normal 50 Hz log an unknown fault (it did)."""
    root, model, normal, _ = setup
    slower = simulate_folder(tmp_path / "slower", [get_fault("F10")], 3,
                             SimulationConfig(duration_s=60.0, rate_hz=50.0, arm=HEAVY), seed=78, progress=False).files
    thresholds = {}
    for name, logs in (("native", normal), ("slower", slower)):
        cli("calibrate", model, *logs, "--out", tmp_path / f"{name}.pt", check_rc=0)
        thresholds[name] = Diagnoser.load(tmp_path / f"{name}.pt").calibration["noise_threshold"]
    assert 0.5 < thresholds["slower"] / thresholds["native"] < 2, thresholds
    read = json.loads(cli("evaluate", tmp_path / "native.pt", *slower, "--json", check_rc=0).stdout)
    assert read["health"]["normal_windows_false_alarms"] < 0.1, read["health"]
    proc = cli("replay", slower[0], "--model", tmp_path / "native.pt", "--save", tmp_path / "r.rrd", check_rc=0)
    assert "windows, resampled from 50.0 Hz to the model's 100 Hz, accuracy" in proc.stdout, proc.stdout


def test_the_span_detectors_have_no_say_across_a_hole_in_a_normal_log(cli, setup, tmp_path):
    """The actuator detector over five windows read effort and command across a hole (5 s of the joint states
    lost: the grid holds an interpolation there) and called the 6 s after it a stuck actuator. Now the windows
    touching the hole get no verdict and every other window of the normal log reads normal."""
    from robots import rewrite_joint_states

    root, model, _, _ = setup
    logs = simulate_folder(tmp_path / "normal", [get_fault("F10")], 7, SimulationConfig(duration_s=60.0, arm=HEAVY),
                           seed=79, progress=False).files
    log, calibration = logs[0], logs[1:]  # six minutes: the actuator's span detector needs 100 held-out windows
    cli("calibrate", model, *calibration, "--out", tmp_path / "heavy.pt", check_rc=0)
    assert Diagnoser.load(tmp_path / "heavy.pt").health.actuator_long_threshold is not None

    def hole(t, names, pos, vel, eff):
        lost = (t >= 25.0) & (t < 30.0)
        return tuple(np.where(lost[:, None], np.nan, a) for a in (pos, vel, eff))

    holed = rewrite_joint_states(log, tmp_path / "holed.mcap", topic="/joint_states", edit=hole)
    out = cli("replay", holed, "--model", tmp_path / "heavy.pt", "--save", tmp_path / "r.rrd", "--json", check_rc=0)
    rep = json.loads(out.stdout.split("\nsaved")[0])
    joint = rep["summary"]["per_joint"][0]
    assert joint["no_verdict_windows"] > 0 and joint["verdict"] == "F10", joint
    assert joint["fault_windows"] == 0, joint
