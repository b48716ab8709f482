"""The closed loop: the fault signatures the paper's equations imply, timing, determinism."""

import math
import re

import numpy as np
import pytest

from replay import NORMAL, ConfigError, RunSpec, SimulationConfig, get_fault, run_seed, simulate_runs

CLEAN = SimulationConfig(duration_s=6.0, snr_db=math.inf)


def _one(fault_id, config=CLEAN, **kw):
    runs = simulate_runs(config, [RunSpec(get_fault(fault_id), seed=3, **kw)])
    return runs, 0


def test_sampling_count_and_timing():
    runs = simulate_runs(SimulationConfig(duration_s=2.5, rate_hz=200.0), [RunSpec(seed=1)])
    assert runs.position.shape == (1, 500, 1)
    np.testing.assert_allclose(np.diff(runs.time_s), 1 / 200.0)
    assert runs.config.substeps * runs.config.rate_hz >= 1000


def test_sensor_faults_read_what_the_equations_say():
    r, b = _one("F9")
    assert np.all(r.position[b] == 0.0) and np.all(r.velocity[b] == 0.0)  # y = 0
    r, b = _one("F8")
    assert np.all(r.position[b] == 0.3) and np.all(r.velocity[b] == 0.0)  # y = 0.3, stuck
    r, b = _one("F7")
    np.testing.assert_allclose(r.position[b], 0.8 * r.true_position[b])
    r, b = _one("F6")
    np.testing.assert_allclose(r.position[b], r.true_position[b] + 0.1)


def test_actuator_faults_deliver_what_the_equations_say():
    r, b = _one("F4")
    assert np.all(r.effort[b] == 0.0)  # broken: no torque
    r, b = _one("F3")
    assert np.all(r.effort[b] == 30.0)  # stuck: 30 N m whatever the command
    r, b = _one("F2")
    np.testing.assert_allclose(r.effort[b], 0.8 * r.command[b])
    r, b = _one("F1")
    np.testing.assert_allclose(r.effort[b], r.command[b] + 5.0)
    r, b = _one("F10")
    np.testing.assert_array_equal(r.effort[b], r.command[b])
    np.testing.assert_array_equal(r.position[b], r.true_position[b])


def test_normal_run_tracks_the_reference_inside_the_limits():
    r, b = _one("F10", SimulationConfig(duration_s=20.0, snr_db=math.inf))
    assert np.abs(r.reference[b]).max() < 0.8 * r.config.joint_limit_rad + 1e-9
    assert np.abs(r.reference[b] - r.true_position[b]).max() < 0.05
    assert np.abs(r.command[b]).max() <= r.config.torque_limit


def test_joint_limits_hold_when_the_loop_is_open():
    r, b = _one("F9", SimulationConfig(duration_s=10.0, snr_db=math.inf))  # sensor reads 0: controller pushes on
    assert np.abs(r.true_position[b]).max() <= r.config.joint_limit_rad + 1e-12


def test_onset_splits_the_run():
    r, b = _one("F3", onset_s=3.0)
    t = r.time_s
    assert np.all(r.effort[b][t >= 3.0] == 30.0)
    np.testing.assert_array_equal(r.effort[b][t < 3.0], r.command[b][t < 3.0])


def test_fault_on_a_chosen_joint_of_a_three_link_arm():
    config = SimulationConfig(duration_s=4.0, joints=3, snr_db=math.inf)
    r = simulate_runs(config, [RunSpec(get_fault("F4"), fault_joint=1, seed=5)])
    assert np.all(r.effort[0, :, 1] == 0.0)
    assert np.any(r.effort[0, :, 0] != 0.0) and np.any(r.effort[0, :, 2] != 0.0)
    tracking = np.abs(r.reference[0] - r.true_position[0]).mean(axis=0)
    assert tracking[1] > 5 * tracking[0]


def test_noise_at_the_given_snr():
    clean = simulate_runs(SimulationConfig(duration_s=20.0, snr_db=math.inf), [RunSpec(seed=9)])
    noisy = simulate_runs(SimulationConfig(duration_s=20.0, snr_db=10.0), [RunSpec(seed=9)])
    for name in ("position", "velocity", "effort"):
        signal, noise = getattr(clean, name)[0], getattr(noisy, name)[0] - getattr(clean, name)[0]
        snr = 10 * np.log10(signal.var() / noise.var())
        assert 9.5 < snr < 10.5, (name, snr)
    np.testing.assert_array_equal(clean.command, noisy.command)  # the command is digital: no noise


def test_same_seed_same_data_other_seed_other_data():
    specs = [RunSpec(get_fault("F2"), seed=run_seed(0, "F2", i), index=i) for i in range(2)]
    a = simulate_runs(SimulationConfig(duration_s=3.0), specs)
    b = simulate_runs(SimulationConfig(duration_s=3.0), specs)
    np.testing.assert_array_equal(a.position, b.position)
    assert not np.array_equal(a.position[0], a.position[1])
    assert run_seed(0, "F2", 0) != run_seed(1, "F2", 0) != run_seed(0, "F3", 0)


@pytest.mark.parametrize("kwargs, message", [
    ({"duration_s": 0}, "the duration (s) must be a positive"),
    ({"rate_hz": -5}, "the rate (Hz) must be a positive"),
    ({"rate_hz": 2000}, "above the integration rate"),
    ({"snr_db": float("nan")}, "SNR must be a number"),
])
def test_bad_config(kwargs, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        SimulationConfig(**kwargs)


@pytest.mark.parametrize("change, message", [
    ({"torque_limit": (60.0, 0.0)}, "torque limit must be one positive number or one per joint"),
    ({"torque_limit": (60.0, 60.0, 60.0)}, "torque limit must be one positive number or one per joint"),
    ({"reference_band_hz": (0.5, 0.05)}, "reference band must be (low, high) with 0 < low < high Hz"),
    ({"reference_band_hz": (0.0, 0.5)}, "reference band must be (low, high) with 0 < low < high Hz"),
    ({"bandwidth_rad_s": -30.0}, "the controller's bandwidth (rad/s) must be a positive number"),
])
def test_bad_arm_settings_are_rejected(change, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        SimulationConfig(joints=2, **change)


def test_per_joint_torque_limits_and_reference_band():
    config = SimulationConfig(duration_s=20.0, joints=2, snr_db=math.inf, torque_limit=(60.0, 3.0),
                              reference_band_hz=(0.01, 0.02))
    r = simulate_runs(config, [RunSpec(seed=4)])
    assert np.abs(r.command[0, :, 0]).max() < 60.0 and np.abs(r.command[0, :, 1]).max() == 3.0
    fast = simulate_runs(SimulationConfig(duration_s=20.0, joints=2, snr_db=math.inf), [RunSpec(seed=4)])
    # the same seed in a far lower band: a far slower reference
    assert np.abs(r.reference_velocity).max() < 0.1 * np.abs(fast.reference_velocity).max()


def test_faults_outside_the_ten_dead_zone_and_noise_bursts(tmp_path):
    """A dead zone delivers nothing below its torque and that much less above it; noise bursts read the
    true position plus noise inside bursts only, from the onset; both survive the log's metadata."""
    from replay import BURST_S, config_from_metadata, custom_fault, read_joint_log, run_metadata, write_run_log

    dead = custom_fault(dead_zone=3.0)
    r = simulate_runs(CLEAN, [RunSpec(dead, seed=3, onset_s=2.0)])
    after, cmd = r.time_s >= 2.0, r.command[0, :, 0]
    want = np.where(np.abs(cmd) > 3.0, cmd - 3.0 * np.sign(cmd), 0.0)
    np.testing.assert_allclose(r.effort[0, after, 0], want[after])
    np.testing.assert_array_equal(r.effort[0, ~after, 0], cmd[~after])

    bursts = custom_fault(burst_std=0.2)
    r = simulate_runs(CLEAN, [RunSpec(bursts, seed=3, onset_s=2.0)])
    noise = r.position[0, :, 0] - r.true_position[0, :, 0]
    assert np.all(noise[r.time_s < 2.0] == 0.0)
    noisy = noise != 0.0
    assert 0.1 < noisy[r.time_s >= 2.0].mean() < 0.35  # 0.2 s bursts about 1 s apart
    assert 0.1 < noise[noisy].std() < 0.3
    edges = np.flatnonzero(np.diff(noisy.astype(int)) == 1)
    assert len(edges) >= 2 and np.diff(edges).min() > 0  # separate bursts
    assert noisy.sum() / len(edges) <= BURST_S * r.config.rate_hz * 2 + 1  # each about BURST_S long (or two merged)

    config, spec = config_from_metadata(run_metadata(r.config, r.specs[0]))
    assert (spec.fault.burst_std, spec.fault.dead_zone, spec.fault.id) == (0.2, 0.0, "custom")
    write_run_log(tmp_path / "bursts.mcap", r, 0)
    assert read_joint_log(tmp_path / "bursts.mcap").run["fault_id"] == "custom"
    with pytest.raises(ConfigError, match="dead_zone must be >= 0"):
        custom_fault(dead_zone=-1.0)


def test_a_log_opens_in_the_loops_steady_state():
    """The loop runs before the log starts: the first samples lag the reference as the later ones do (a loop
    started on the reference tracked it perfectly at first, a transient that flagged every log's first window)."""
    r, b = _one("F10")
    lag = np.abs(r.reference[b, :, 0] - r.true_position[b, :, 0])
    assert lag[0] > 0.3 * np.median(lag[:100])
    cmd_step = np.abs(np.diff(r.command[b, :30, 0]))
    assert cmd_step[:5].max() < 3 * np.median(np.abs(np.diff(r.command[b, :, 0]))) + 1e-9


@pytest.mark.parametrize("fault", ["F8", "F6"])
def test_a_run_with_a_mid_run_onset_has_the_noise_of_its_normal_twin(fault):
    """A sensor's noise is the sensor's, whatever the fault does: a run whose fault starts mid-run carries the
    noise of the normal run of its seed, sample for sample, so it is that run until the onset. (Sized on the
    whole run, a stuck reading's torque swings raised the noise before the onset; sized on the part before it,
    a few seconds of the slow reference lowered it.)"""
    specs = [RunSpec(get_fault(fault), seed=4, onset_s=5.0), RunSpec(NORMAL, seed=4)]
    clean = simulate_runs(SimulationConfig(duration_s=20.0, snr_db=math.inf), specs)
    noisy = simulate_runs(SimulationConfig(duration_s=20.0, snr_db=10.0), specs)
    before = clean.time_s < 5.0
    for name in ("position", "velocity", "effort"):
        c, n = getattr(clean, name), getattr(noisy, name)
        np.testing.assert_allclose(n[0][before], n[1][before], rtol=0, atol=1e-9)
        np.testing.assert_allclose(n[0] - c[0], n[1] - c[1], rtol=0, atol=1e-9)
        assert np.abs(n[0][~before] - n[1][~before]).max() > 0.01  # the fault shows after the onset
    np.testing.assert_allclose((noisy.effort[1] - clean.effort[1]).std(0) / (clean.effort[1].std(0) * 10 ** -0.5),
                               1.0, rtol=0.1)  # at the SNR
