"""`jointdiag bench --transfer --quick`: the transfer benchmark end to end, small; and its 3-joint model
calibrated and used through the CLI as a user would, on a simulated arm and on a UR's bags."""

import json
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from conftest import run_cli
from diagnose import Diagnoser, diagnose_log
from replay import read_joint_log
from robots import JTC_TOPIC, write_jtc_bag


@pytest.fixture(scope="module")
def quick_bench(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    proc = run_cli("bench", "--transfer", "--quick", "--out", out, check_rc=0)
    return proc, out / "transfer-quick"


def test_transfer_quick_writes_a_table_per_condition(quick_bench):
    proc, folder = quick_bench
    assert "bench --transfer --quick done" in proc.stdout
    md = (folder / "transfer.md").read_text()
    for joints in (1, 3):
        for where in ("inside", "outside"):
            assert f"## {joints} joint(s), target arms {where} the training ranges" in md
    rows = json.loads((folder / "transfer.json").read_text())["rows"]
    assert {(r["joints"], r["where"]) for r in rows} == {(j, w) for j in (1, 3) for w in ("inside", "outside")}
    for r in rows:
        c = r["calibrated"]
        assert 0 <= c["accuracy"] <= 1 and 0 <= c["network_accuracy"] <= 1 and c["windows"] > 0
        assert set(c["recall"]) <= {f"F{i}" for i in range(1, 11)} and c["localised"] is not None
        assert r["normal_runs"]["runs"] >= 1 and 0 <= r["normal_runs"]["window_fpr"] <= 1
        assert set(r["novel"]) == {"sensor gain 0.5", "actuator gain 0.5", "sensor noise bursts 0.5 rad",
                                   "actuator dead zone 2 N m"}
        assert all(0 <= v["unknown"] <= v["fault"] <= v["runs"] == 1 for v in r["novel"].values())
        assert all(sum(v["verdicts"].values()) == 1 and v["top_wrong"] <= v["fault"] - v["unknown"] - (v["kin"] or 0)
                   for v in r["novel"].values())
        assert r["novel"]["sensor gain 0.5"]["kin"] in (0, 1) and r["novel"]["sensor noise bursts 0.5 rad"]["kin"] is None
        assert len(r["onset"]["delays_s"]) + r["onset"]["missed"] == 9  # one run of each fault
        # the healthy joints of the 9 faulty runs of each set (one run of each fault): none on 1 joint, 2 a run on 3
        for h in r["healthy_joints"].values():
            assert h["joints"] == 9 * (r["joints"] - 1) and 0 <= h["with_fault_verdict"] <= h["joints"]
        assert r["calibration_s"] >= 120  # 5 normal runs of 30 s


def test_an_uncalibrated_model_of_several_arms_reads_other_arms_normal_runs_as_normal(tmp_path):
    """Until it is calibrated, a model of several arms judges a log through its own normal part, all its arms'
    pooled, with a health check fitted on its arms' normal runs read that way (the validation runs setting the
    thresholds): `batch` of normal runs of arms it never saw, inside the ranges, finds them normal."""
    from diagnose import TrainConfig, fit_on_windows, load_windows
    from replay import SimulationConfig, draw_arms, get_fault, simulate_folder

    config = SimulationConfig(duration_s=20.0)
    simulate_folder(tmp_path / "train", [get_fault(f) for f in ("F1", "F6", "F10")], 2, config, seed=4,
                    arms=draw_arms(8, 1, seed=11), normal_runs=3, progress=False)
    res = fit_on_windows(load_windows(tmp_path / "train", "multi", 216, 29, progress=False), "resnet", "multi",
                         train_cfg=TrainConfig(epochs=2, seed=0), progress=False)
    res.attach_maps()
    res.diagnoser.save(tmp_path / "arms.pt")
    assert res.diagnoser.health.noise_threshold is not None  # a full health check: enough validation windows
    normal = simulate_folder(tmp_path / "unseen", [get_fault("F10")], 1, config, seed=5,
                             arms=draw_arms(4, 1, seed=12), normal_runs=2, progress=False).files
    proc = run_cli("batch", *normal, "--model", tmp_path / "arms.pt", "--out", tmp_path / "report", check_rc=0)
    assert "calibrate" in proc.stderr  # the warning that a model of several arms is used as it is
    runs = pl.read_parquet(tmp_path / "report" / "runs.parquet")
    assert runs.height == len(normal) == 9 and (runs["verdict"] == "F10").all(), runs["verdict"].to_list()
    windows = pl.read_parquet(tmp_path / "report" / "windows.parquet").filter(pl.col("verdict").is_not_null())
    assert windows.filter(pl.col("verdict") != "F10").height <= 0.01 * windows.height


def test_an_actuator_gain_is_flagged_on_its_joint_of_a_3_joint_arm(quick_bench, tmp_path):
    """The actuator detector (effort against command over a window) of a calibrated 3-joint model: the
    bench's run of an actuator gain of 0.5 is a fault on its joint from the first window, the others stay normal."""
    _, folder = quick_bench
    model = next(folder.glob("model-j3-*.pt"))
    calib = next(p for p in (folder / "data").glob("calib-j3-arm-0*") if "-out-" not in p.name)
    proc = run_cli("calibrate", model, calib, "--out", tmp_path / "robot.pt", check_rc=0)
    assert ", actuator " in proc.stdout and Diagnoser.load(tmp_path / "robot.pt").health.actuator_threshold > 0
    runs = sorted(next(p for p in (folder / "data").glob(calib.name.replace("calib-", "novel1-").rsplit("-", 1)[0]
                                                         + "-*")).glob("*.mcap"))
    meta = read_joint_log(runs[0]).metadata["jointdiag.run"]
    assert float(meta["rho"]) == 0.5  # the bench's second fault outside the ten
    run_cli("batch", runs[0].parent, "--model", tmp_path / "robot.pt", "--out", tmp_path / "report", check_rc=0)
    run = pl.read_parquet(tmp_path / "report" / "runs.parquet").row(0, named=True)
    assert run["verdict"] != "F10" and run["first_alarm_joint"] == meta["fault_joint"]
    windows = pl.read_parquet(tmp_path / "report" / "windows.parquet").filter(pl.col("verdict").is_not_null())
    faulty = windows.filter(pl.col("joint") == meta["fault_joint"])
    assert faulty.filter(pl.col("verdict") == "F10").height == 0 and faulty.height > 10
    assert windows.filter((pl.col("joint") != meta["fault_joint"]) & (pl.col("verdict") != "F10")).height == 0
    # the bench's models have no t-SNE maps: replay records without them (it refused such a model)
    proc = run_cli("replay", runs[0], "--model", tmp_path / "robot.pt", "--save", tmp_path / "r.rrd", check_rc=0)
    assert "the model has no t-SNE reference maps" in proc.stderr and (tmp_path / "r.rrd").stat().st_size > 0


def test_a_ur_logging_amperes_against_its_torque_command_has_its_weak_drive_flagged(quick_bench, tmp_path):
    """A UR under an effort-commanding JTC, in rosbag2 bags written by rosbags: its /joint_states effort is
    motor current (A), the controller's output.effort torque (N m). Calibration fits the actuator map (A per
    N m), so the actuator detector gets a threshold as on a simulated arm (as logged, effort minus command
    is mostly the command: the threshold was 1e5); a drive delivering 0.8 of its command from 15 s on is
    flagged on its joint within a second, and a normal bag stays normal. The batch tells how long each bag
    moves beyond the range its calibration covered."""
    _, folder = quick_bench
    model = next(folder.glob("model-j3-*.pt"))
    written = [write_jtc_bag(tmp_path / "cal" / f"ur{k}", "humble", duration_s=70.0, seed=50 + k) for k in range(3)]
    cal = [w.path for w in written]
    normal = write_jtc_bag(tmp_path / "today" / "normal", "jazzy", duration_s=40.0, seed=60).topics[JTC_TOPIC]
    write_jtc_bag(tmp_path / "today" / "weak", "jazzy", duration_s=40.0, seed=61, weak=("elbow_joint", 15.0, 0.8))
    proc = run_cli("calibrate", model, *cal, "--out", tmp_path / "ur.pt", check_rc=0)
    ur = Diagnoser.load(tmp_path / "ur.pt")
    np.testing.assert_allclose(ur.preprocess.robot.actuator.gain, 1 / 0.12, rtol=0.02)  # the fixture's A per N m
    assert 0 < ur.health.actuator_threshold < 10 and "effort per unit of command 8.3" in proc.stdout
    run_cli("batch", tmp_path / "today", "--model", tmp_path / "ur.pt", "--out", tmp_path / "report", check_rc=0)
    runs = {Path(r["file"]).name: r for r in pl.read_parquet(tmp_path / "report" / "runs.parquet").iter_rows(named=True)}
    assert runs["normal"]["verdict"] == "F10" and runs["normal"]["first_alarm_s"] is None
    assert runs["weak"]["first_alarm_joint"] == "elbow_joint" and 15.0 <= runs["weak"]["first_alarm_s"] < 16.0
    windows = pl.read_parquet(tmp_path / "report" / "windows.parquet").filter(pl.col("verdict").is_not_null())
    assert windows.filter((pl.col("joint") != "elbow_joint") & (pl.col("verdict") != "F10")).height == 0
    # the calibrated range, from what the fixture wrote: the reference's, 5 % wider, and its top speed
    ref = np.concatenate([w.topics[JTC_TOPIC].position for w in written])
    speed = np.abs(np.concatenate([w.topics[JTC_TOPIC].velocity for w in written])).max(0)
    low, high = ref.min(0), ref.max(0)
    out = ((normal.position < low - 0.05 * (high - low)) | (normal.position > high + 0.05 * (high - low))
           | (np.abs(normal.velocity) > 1.05 * speed))
    expected = out.sum(0).max() / 100.0  # the joint longest beyond, at the bag's 100 Hz
    assert expected > 1.0  # the fixture's motions differ from bag to bag
    assert runs["normal"]["beyond_calibration_s"] == pytest.approx(expected, abs=0.1)
    # the range is the reference's: beyond it the features judge nothing (replay says so)
    assert diagnose_log(tmp_path / "today" / "normal", ur).summary()["beyond_calibration_of"] == "reference"
