"""`jointdiag replay` into .rrd files, read back with Rerun's reader and `rerun rrd verify`."""

import json
import subprocess

import numpy as np
import pytest
from foreign import write_foreign_log
from rrd import read_rrd, seconds

from diagnose import Diagnoser
from diagnose import TrainConfig
from diagnose import fit_on_windows, load_windows
from replay import get_fault
from replay import simulate_folder
from replay import read_joint_log
from replay import SimulationConfig

FAULT_IDS = ("F3", "F6", "F9", "F10")


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    root = tmp_path_factory.mktemp("model")
    simulate_folder(root / "train", [get_fault(f) for f in FAULT_IDS], 3, SimulationConfig(duration_s=10.0),
                    seed=2, progress=False)
    ws = load_windows(root / "train", "multi", window=100, stride=20, progress=False)
    res = fit_on_windows(ws, "resnet", "multi", "run", TrainConfig(epochs=3, seed=0), progress=False)
    res.attach_maps()
    path = root / "model.pt"
    res.diagnoser.save(path)
    return path


@pytest.fixture(scope="module")
def onset_log(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    s = simulate_folder(out, [get_fault("F3")], 1, SimulationConfig(duration_s=10.0), onset_s=5.0, seed=99,
                        progress=False)
    return s.files[0]


def test_replay_writes_a_recording_that_reads_back(cli, model, onset_log, tmp_path, rerun_bin):
    out = tmp_path / "run.rrd"
    proc = cli("replay", onset_log, "--model", model, "--save", out, check_rc=0)
    assert f"saved {out}" in proc.stdout and "joint_1:" in proc.stdout
    assert subprocess.run([rerun_bin, "rrd", "verify", str(out)], capture_output=True).returncode == 0
    stores, ents = read_rrd(out)
    assert [s.recording_id for s in stores] == ["F3-actuator-stuck-0000"]
    log = read_joint_log(onset_log)
    pos = ents["/joints/joint_1/angle/position"]
    t = seconds([v for v in pos["time"] if v is not None])
    np.testing.assert_allclose(t, (log.time_ns - log.time_ns[0]) / 1e9)
    values = np.array([v for v in pos["Scalars:scalars"] if v is not None]).reshape(-1)
    np.testing.assert_array_equal(values, log.position[:, 0])
    diag = Diagnoser.load(model)
    windows = (1000 - diag.window) // diag.stride + 1
    prob = ents["/joints/joint_1/probability"]
    p = np.array([v for v in prob["Scalars:scalars"] if v is not None])
    assert p.shape == (windows, 10)
    np.testing.assert_allclose(p.sum(1), 1, atol=1e-5)
    ends = seconds([v for v in prob["time"] if v is not None])
    np.testing.assert_allclose(ends, (diag.window - 1 + diag.stride * np.arange(windows)) / 100.0)
    for view in ("input", *[f"block{i}" for i in range(1, 9)], "output"):
        ref = ents[f"/tsne/{view}/reference"]
        assert len(ref["Points2D:positions"][0]) == len(diag.tsne[view]["labels"])
        pts = [v for v in ents[f"/tsne/{view}/joint_1"]["Points2D:positions"] if v is not None]
        assert len(pts) == windows and all(len(v) == 1 for v in pts)  # one point per window
    # signals of one unit per plot: torques apart from angles
    assert "/joints/joint_1/torque/effort" in ents and "/joints/joint_1/velocity/velocity" in ents
    score = np.array([v for v in ents["/joints/joint_1/health/score"]["Scalars:scalars"] if v is not None])
    threshold = np.array([v for v in ents["/joints/joint_1/health/threshold"]["Scalars:scalars"] if v is not None])
    assert score.shape == threshold.shape == (windows, 1) and np.all(threshold == diag.health.threshold)
    health = [s[0] for s in ents["/joints/joint_1/health_state"]["StateChange:state"] if s]
    verdict = [s[0] for s in ents["/joints/joint_1/verdict"]["StateChange:state"] if s]
    assert set(health) <= {"normal", "fault"} and health[0] == ("fault" if score[0, 0] > threshold[0, 0] else "normal")
    assert ("fault" in health) == any(v != "F10 normal" for v in verdict)
    gt = [s for s in ents["/joints/joint_1/ground_truth"]["StateChange:state"] if s]
    assert gt[:2] == [["F10 normal"], ["F3 actuator stuck"]]
    events = [e for e in ents["/events"].get("TextLog:text", []) if e]
    assert events and all(" s joint_1: " in e[0] and ", p = " in e[0] for e in events)
    assert "/__properties/model" in ents and "/__properties/run" in ents
    # The blueprint is embedded as its own store, with the views the recording is read through.
    import rerun.chunk as rc

    reader = rc.RrdReader(out)
    (bp,) = reader.blueprints()
    views = {n for ch in reader.stream(store=bp) for col in [ch.to_record_batch()]
             if "ViewBlueprint:display_name" in col.schema.names
             for v in col.column("ViewBlueprint:display_name").to_pylist() if v for n in v}
    assert {"joint_1: angle", "joint_1: velocity", "joint_1: torque", "joint_1: class probabilities",
            "joint_1: health score and threshold", "verdict, health and ground truth", "t-SNE: block8",
            "fault events"} <= views


def test_replay_json_and_default_sink(cli, model, onset_log, tmp_path):
    log = tmp_path / "copy.mcap"
    log.write_bytes(onset_log.read_bytes())
    d = json.loads(cli("replay", log, "--model", model, "--json", check_rc=0).stdout.split("\nsaved")[0])
    assert (tmp_path / "copy.rrd").exists()  # no sink given: saved beside the log
    s = d["summary"]
    assert s["run_id"] == "F3-actuator-stuck-0000" and s["windows"] == len(d["windows"])
    row = s["per_joint"][0]
    assert row["truth"] == "F3" and row["onset_s"] == pytest.approx(5.0)
    assert {"class_id", "confidence", "end_s", "truth"} <= set(d["windows"][0])


def test_live_replay_reports_latency(cli, model, onset_log, tmp_path):
    proc = cli("replay", onset_log, "--model", model, "--save", tmp_path / "live.rrd", "--speed", "20",
               "--end", "4", check_rc=0)
    assert "verdict latency after a window's last sample: median" in proc.stdout


def test_multi_joint_and_resampled_logs(cli, model, tmp_path):
    s = simulate_folder(tmp_path / "arm", [get_fault("F9")], 1, SimulationConfig(duration_s=6.0, joints=2,
                        rate_hz=200.0), fault_joint=1, seed=4, progress=False)
    out = tmp_path / "arm.rrd"
    # a model of a 1-joint arm knows nothing of a 2-joint arm's coupling: calibrate first, it says
    proc = cli("replay", s.files[0], "--model", model, "--save", out)
    assert proc.returncode == 2 and "calibrate" in proc.stderr and not out.exists()
    normal = simulate_folder(tmp_path / "normal", [get_fault("F10")], 2, SimulationConfig(duration_s=90.0, joints=2,
                             rate_hz=200.0), seed=5, progress=False)
    two = tmp_path / "two-joints.pt"
    cli("calibrate", model, *normal.files, "--out", two, check_rc=0)
    d = json.loads(cli("replay", s.files[0], "--model", two, "--save", out, "--json", check_rc=0).stdout
                   .split("\nsaved")[0])
    assert d["summary"]["joints"] == ["joint_1", "joint_2"] and d["summary"]["resampled_from_hz"] == 200.0
    _, ents = read_rrd(out)
    assert "/joints/joint_2/probability" in ents and "/tsne/block8/joint_2" in ents
    # one joint of the arm: read with the other (the robot model couples them; it was refused), reported alone
    one = json.loads(cli("replay", s.files[0], "--model", two, "--joint", "joint_2", "--save", tmp_path / "j2.rrd",
                         "--json", check_rc=0).stdout.split("\nsaved")[0])
    assert one["summary"]["joints"] == ["joint_2"] and [j["joint"] for j in one["summary"]["per_joint"]] == ["joint_2"]
    assert one["summary"]["per_joint"][0] == d["summary"]["per_joint"][1]  # the arm's diagnosis of joint_2
    assert {w["joint"] for w in one["windows"]} == {"joint_2"}
    proc = cli("replay", s.files[0], "--model", two, "--joint", "joint_9", "--save", tmp_path / "j9.rrd")
    assert proc.returncode == 2 and "--joint joint_9: the model is calibrated for the joints joint_1, joint_2" \
        in proc.stderr and not (tmp_path / "j9.rrd").exists(), proc.stderr
    proc = cli("replay", s.files[0], "--model", two, "--joint", "joint_2", "--joint-names", "joint_1,joint_2",
               "--save", tmp_path / "both.rrd")
    assert proc.returncode == 2 and "give --joint or --joint-names, not both" in proc.stderr, proc.stderr


@pytest.mark.parametrize("case", ["no-command", "too-coarse", "missing-model", "bad-out", "short", "dead-velocity"])
def test_bad_input(cli, model, onset_log, tmp_path, case):
    t = 10**18 + np.arange(600, dtype=np.int64) * 10_000_000
    if case == "no-command":
        log = tmp_path / "robot.mcap"
        write_foreign_log(log, t, [["a"]] * 600, np.zeros((600, 1)), np.zeros((600, 1)), np.zeros((600, 1)))
        args, msg = [log, "--model", model], "need the reference and command topic"
    elif case == "too-coarse":
        s = simulate_folder(tmp_path / "slow", [get_fault("F10")], 1, SimulationConfig(duration_s=20.0, rate_hz=20.0),
                            progress=False)
        args, msg = [s.files[0], "--model", model], "too coarse to resample"
    elif case == "missing-model":
        args, msg = [onset_log, "--model", tmp_path / "none.pt"], "no such model file"
    elif case == "bad-out":
        blocker = tmp_path / "file"
        blocker.write_text("x")
        args, msg = [onset_log, "--model", model, "--save", blocker / "x.rrd"], "is a file, not a folder"
    elif case == "short":
        s = simulate_folder(tmp_path / "short", [get_fault("F10")], 1, SimulationConfig(duration_s=0.5),
                            progress=False)
        args, msg = [s.files[0], "--model", model], "shorter than one window"
    else:  # once every window "touched a gap" and the run passed with no verdict, exit 0
        from robots import rewrite_joint_states
        dead = rewrite_joint_states(onset_log, tmp_path / "dead.mcap", topic="/joint_states",
                                    edit=lambda t, names, pos, vel, eff: (pos, np.full_like(vel, np.nan), eff))
        args, msg = [dead, "--model", model], f"{dead}: its velocity of joint_1 is NaN throughout"
    proc = cli("replay", *args)
    assert proc.returncode == 2 and msg in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
    assert not list(tmp_path.rglob("*.rrd")) and not list(tmp_path.rglob("*.part"))
