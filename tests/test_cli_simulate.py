"""`jointdiag simulate` as a user runs it: outputs, determinism, bad input."""

import hashlib

import pytest
from mcap.reader import make_reader


def _messages_digest(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for _s, ch, msg in make_reader(f).iter_messages(log_time_order=True):
            h.update(ch.topic.encode() + msg.log_time.to_bytes(8, "little") + msg.data)
    return h.hexdigest()


def test_simulate_every_fault(cli, tmp_path):
    out = tmp_path / "runs"
    proc = cli("simulate", "--out", out, "--runs-per-fault", 2, "--duration", 3, "--seed", 4, check_rc=0)
    files = sorted(p.name for p in out.glob("*.mcap"))
    assert len(files) == 20
    assert "F3-actuator-stuck-0001.mcap" in files and "F10-normal-0000.mcap" in files
    assert "wrote 20 log(s)" in proc.stdout and proc.stdout.count("\n") == 1
    with open(out / "F3-actuator-stuck-0000.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary.statistics.channel_message_counts[1] == 300


def test_same_arguments_same_message_data(cli, tmp_path):
    args = ["--faults", "F2,F8", "--runs-per-fault", 2, "--duration", 2, "--seed", 9, "--joints", 2,
            "--fault-joint", "joint_2", "--onset", 1]
    cli("simulate", "--out", tmp_path / "a", *args, check_rc=0)
    cli("simulate", "--out", tmp_path / "b", *args, check_rc=0)
    cli("simulate", "--out", tmp_path / "c", *args[:-6], "--seed", 10, check_rc=0)
    for p in (tmp_path / "a").glob("*.mcap"):
        assert _messages_digest(p) == _messages_digest(tmp_path / "b" / p.name)
        assert _messages_digest(p) != _messages_digest(tmp_path / "c" / p.name)


def test_existing_folder_is_added_to(cli, tmp_path):
    cli("simulate", "--out", tmp_path, "--faults", "F1", "--runs-per-fault", 2, "--duration", 1, check_rc=0)
    before = {p.name: p.read_bytes() for p in tmp_path.glob("*.mcap")}
    proc = cli("simulate", "--out", tmp_path, "--faults", "F1", "--runs-per-fault", 1, "--duration", 1, check_rc=0)
    assert "already held 2" in proc.stdout
    after = {p.name: p.read_bytes() for p in tmp_path.glob("*.mcap")}
    assert set(after) == set(before) | {"F1-actuator-offset-0002.mcap"}
    assert all(after[k] == v for k, v in before.items())


@pytest.mark.parametrize("args, message", [
    (["--faults", "F1,F12"], "unknown fault id 'F12'"),
    (["--duration", "0"], "the duration (s) must be a positive number"),
    (["--duration", "-3"], "the duration (s) must be a positive number"),
    (["--rate", "0"], "the rate (Hz) must be a positive number"),
    (["--rate", "5000"], "above the integration rate"),
    (["--snr-db", "loud"], "SNR must be a number in dB"),
    (["--fault-joint", "3"], "--fault-joint joint_3: the arm has 1 joint(s), joint_1"),
    (["--faults", "F3", "--onset", "1"], "onset 1 s is at or after the end of a 1-s run"),
])
def test_bad_input_one_line_exit_2_nothing_written(cli, tmp_path, args, message):
    out = tmp_path / "out"
    proc = cli("simulate", "--out", out, "--duration", 1, *args)
    assert proc.returncode == 2
    assert message in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert not list(tmp_path.rglob("*.mcap")) and not list(tmp_path.rglob("*.part"))
    assert not out.exists()  # an onset past the end left an empty folder


def test_output_path_that_is_a_file_or_cannot_be_written(cli, tmp_path):
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    for out, message in ((blocker, "is a file, not a folder"), (blocker / "sub", "cannot write here")):
        proc = cli("simulate", "--out", out, "--duration", 1)
        assert proc.returncode == 2 and message in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr


def _runs(folder):
    """Each log's run metadata, by file name (read back with the reader users call)."""
    from replay import read_joint_log
    return {p.name: read_joint_log(p).run for p in sorted(folder.glob("*.mcap"))}


def test_randomize_spreads_the_runs_over_drawn_arms(cli, tmp_path):
    out = tmp_path / "arms"
    args = ["--randomize", "--arms", 3, "--runs-per-fault", 3, "--faults", "F4,F10", "--normal-runs", 2,
            "--duration", 1, "--joints", 2, "--seed", 5]
    proc = cli("simulate", "--out", out, *args, check_rc=0)
    assert "wrote 12 log(s)" in proc.stdout and "over 3 drawn arm(s)" in proc.stdout and proc.stdout.count("\n") == 2
    assert "note: a run is shorter than the default window (216 samples)" in proc.stdout  # (1 s at 100 Hz)
    runs = _runs(out)
    assert sorted(runs) == [f"F10-normal-{i:04d}.mcap" for i in range(9)] + \
        [f"F4-actuator-broken-{i:04d}.mcap" for i in range(3)]
    arm_of = {name: meta["arm_id"] for name, meta in runs.items()}
    ids = [arm_of[f"F4-actuator-broken-{i:04d}.mcap"] for i in range(3)]
    assert len(set(ids)) == 3  # run i of a fault on arm i mod K
    assert [arm_of[f"F10-normal-{i:04d}.mcap"] for i in range(9)] == ids * 3  # 1 + 2 normal runs per arm
    for meta in runs.values():  # every file carries its arm's drawn values, the same for the same arm
        same = [m for m in runs.values() if m["arm_id"] == meta["arm_id"]]
        assert all((m["arm"], m["torque_limit"], m["bandwidth_rad_s"], m["payload_kg"], m["reference_band_hz"])
                   == (meta["arm"], meta["torque_limit"], meta["bandwidth_rad_s"], meta["payload_kg"],
                       meta["reference_band_hz"]) for m in same)
    assert len({m["arm"] for m in runs.values()}) == 3
    # adding to the folder: new numbers, the same arms (same seed), nothing overwritten
    before = {p.name: p.read_bytes() for p in out.glob("*.mcap")}
    cli("simulate", "--out", out, *args, check_rc=0)
    after = _runs(out)
    assert len(after) == 24 and all((out / k).read_bytes() == v for k, v in before.items())
    assert {m["arm_id"] for m in after.values()} == set(ids)


def test_a_randomized_run_regenerates_byte_identically_from_its_metadata(cli, tmp_path):
    from replay import config_from_metadata, simulate_runs, write_run_log
    cli("simulate", "--out", tmp_path / "a", "--randomize", "--arms", 2, "--runs-per-fault", 2, "--faults", "F7",
        "--normal-runs", 0, "--duration", 1.5, "--joints", 3, "--fault-joint", "random", "--onset", 0.5, check_rc=0)
    for name, meta in _runs(tmp_path / "a").items():
        config, spec = config_from_metadata(meta)
        again = tmp_path / name
        write_run_log(again, simulate_runs(config, [spec]), 0)
        assert again.read_bytes() == (tmp_path / "a" / name).read_bytes()


def test_fault_joint_random_spreads_over_the_joints(cli, tmp_path):
    from replay import read_joint_log
    cli("simulate", "--out", tmp_path, "--faults", "F4", "--runs-per-fault", 12, "--duration", 1, "--joints", 3,
        "--fault-joint", "random", "--snr-db", "inf", check_rc=0)
    joints = []
    for path in sorted(tmp_path.glob("*.mcap")):
        log = read_joint_log(path)
        joint = log.names.index(log.run["fault_joint"])
        assert (log.effort[:, joint] == 0).all() and (log.effort != 0).any(axis=0).sum() == 2  # F4 is there
        joints.append(joint)
    assert sorted(set(joints)) == [0, 1, 2]


def test_outside_arms(cli, tmp_path):
    proc = cli("simulate", "--out", tmp_path, "--randomize", "--outside", 1.5, "--arms", 2, "--faults", "F1",
               "--runs-per-fault", 2, "--normal-runs", 0, "--duration", 1, check_rc=0)
    assert "over 2 outside drawn arm(s)" in proc.stdout
    assert all(m["arm_id"].startswith("arm-out-") for m in _runs(tmp_path).values())


@pytest.mark.parametrize("args, message", [
    (["--randomize", "--arms", "0"], "number of arms must be a positive integer, got 0"),
    (["--arms", "0"], "--arms needs --randomize"),
    (["--outside", "1.5"], "--outside needs --randomize"),
    (["--randomize", "--normal-runs", "-1"], "normal runs per arm must be an integer >= 0"),
    (["--randomize", "--arm-range", "mass_kg=3:1"], "arm range mass_kg = (3, 1): low is above high"),
    (["--randomize", "--arm-range", "com_fraction=0.5:1.5"], "the centre of mass must lie on the link"),
    (["--randomize", "--arm-range", "band_low_hz=0.1:0.5"], "a band could have low >= high"),
    (["--randomize", "--arm-range", "mass=1:2"], "unknown range 'mass'"),
    (["--randomize", "--arm-range", "mass_kg=heavy"], "expected NAME=LO:HI"),
    (["--randomize", "--arm-range", "bandwidth_rad_s=150:200"], "rad/s is too fast for the integration step of 1 ms"),
    # the range's top, whatever a seed draws (seed 0 draws below 100 rad/s from this one)
    (["--randomize", "--arms", "1", "--arm-range", "bandwidth_rad_s=90:110"], "--arm-range bandwidth_rad_s = 90:110"),
    (["--randomize", "--outside", "1.5", "--arm-range", "bandwidth_rad_s=50:70"], "drawn up to 1.5 times past it"),
    (["--randomize", "--arm-range", "mass_kg=1e308:1e308"], "mass_kg = (1e+308, 1e+308): outside a robot's"),
    (["--randomize", "--arm-range", "length_m=1e-9:1e-8"], "length_m = (1e-09, 1e-08): outside a robot's (0.01 to 10)"),
    (["--randomize", "--arm-range", "bandwidth_rad_s=1:2"], "a loop slower than the reference's fastest band edge"),
    (["--randomize", "--arm-range", "band_high_hz=5:10"], "a loop slower than the reference's fastest band edge"),
    (["--randomize", "--arm-range", "mass_kg=1:2", "--arm-range", "mass_kg=2:3"], "--arm-range mass_kg given twice"),
    (["--randomize", "--outside", "1"], "--outside must be > 1"),
    (["--fault-joint", "sometimes"], "or random, got 'sometimes'"),
])
def test_bad_arm_arguments_one_line_exit_2_nothing_written(cli, tmp_path, args, message):
    out = tmp_path / "out"
    proc = cli("simulate", "--out", out, "--duration", 1, *args)
    assert proc.returncode == 2
    assert message in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
    assert "Traceback" not in proc.stderr and not out.exists()


def test_random_onsets_are_drawn_per_run_and_trained_across(cli, tmp_path):
    """--onset random: each fault run starts faulty at its own time in the middle half of the run; the windows
    across an onset are training windows (the class at their end) and stay out of the accuracy figures."""
    from diagnose import TrainConfig, fit_on_windows, load_windows
    from replay import NORMAL_CLASS, ONSET_SPAN

    out = tmp_path / "onsets"
    cli("simulate", "--out", out, "--onset", "random", "--runs-per-fault", 4, "--faults", "F3,F6,F10",
        "--duration", 8, "--seed", 2, check_rc=0)
    runs = _runs(out)
    onsets = {name: float(meta["onset_s"]) for name, meta in runs.items()}
    faulty = [t for name, t in onsets.items() if not name.startswith("F10")]
    assert len(set(faulty)) == 8 and all(ONSET_SPAN[0] * 8 <= t <= ONSET_SPAN[1] * 8 for t in faulty), onsets
    assert all(t == 0 for name, t in onsets.items() if name.startswith("F10"))
    again = tmp_path / "again"  # the same seed draws the same onsets
    cli("simulate", "--out", again, "--onset", "random", "--runs-per-fault", 4, "--faults", "F3,F6,F10",
        "--duration", 8, "--seed", 2, check_rc=0)
    assert {n: float(m["onset_s"]) for n, m in _runs(again).items()} == onsets
    res = fit_on_windows(load_windows(out, "multi", 100, 20, progress=False), "mlp", train_cfg=TrainConfig(epochs=1),
                         progress=False)
    ws = res.windows
    assert ws.straddle[res.train_idx].any()  # trained across the onsets,
    assert (ws.y[ws.straddle] != NORMAL_CLASS).all()  # as the fault their last sample is in
    assert res.diagnoser.metrics["val"]["windows"] == int((~ws.straddle[res.val_idx]).sum())  # not in the figures
    bad = cli("simulate", "--out", tmp_path / "x", "--onset", "soon")
    assert bad.returncode == 2 and "expected a time in seconds or random" in bad.stderr and not (tmp_path / "x").exists()
