"""Drawn arms: seeded, inside (or outside) their ranges, physically workable, logged with every drawn value."""

import json
import math
from dataclasses import replace

import numpy as np
import pytest
from mcap.reader import make_reader

from replay import (RUN_METADATA, ArmParams, ArmRanges, ConfigError, PlanarArm, RunSpec, SimulationConfig,
                    config_from_metadata, draw_arms, get_fault, read_joint_log, simulate_runs, torque_limits_for,
                    write_run_log)

RANGES = ArmRanges()


def _drawn_values(arm) -> dict[str, np.ndarray]:
    """Every drawn value of an arm, in the units of its range."""
    p = arm.params
    bare = PlanarArm(replace(p, armature=()))  # the armature is drawn as a ratio of the link-side inertia
    return {"mass_kg": np.array(p.mass), "length_m": np.array(p.length),
            "com_fraction": np.array(p.com) / np.array(p.length), "viscous": np.array(p.viscous),
            "coulomb": np.array(p.coulomb), "armature_ratio": np.array(p.armature) / bare.home_inertia(),
            "payload_kg": np.array([p.payload]), "bandwidth_rad_s": np.array([arm.bandwidth_rad_s]),
            "band_low_hz": np.array([arm.reference_band_hz[0]]), "band_high_hz": np.array([arm.reference_band_hz[1]])}


def test_draws_are_seeded_and_inside_the_ranges():
    arms = draw_arms(6, 3, seed=5)
    assert arms == draw_arms(6, 3, seed=5)
    assert arms[:2] == draw_arms(2, 3, seed=5)  # arm i does not depend on how many are drawn
    assert arms[0] != draw_arms(1, 3, seed=6)[0]
    assert len({a.arm_id for a in arms}) == 6 and arms[3].arm_id.startswith("arm-003-")
    for arm in arms:
        assert arm.joints == 3 and len(arm.torque_limit) == 3
        np.testing.assert_allclose(arm.params.inertia, np.array(arm.params.mass) * np.array(arm.params.length)**2 / 12)
        for name, (lo, hi) in RANGES.items():
            x = _drawn_values(arm)[name]
            assert np.all((lo <= x) & (x <= hi)), (arm.arm_id, name, x)


def test_outside_draws_are_outside_and_at_most_beyond_times_past():
    arms = draw_arms(8, 3, seed=5, outside=True, beyond=1.5)
    assert all(a.arm_id.startswith("arm-out-") for a in arms)
    below = above = 0
    for arm in arms:
        for name, (lo, hi) in RANGES.items():
            x = _drawn_values(arm)[name]
            low_side = (lo / 1.5 <= x) & (x < lo)
            high_side = (hi < x) & (x <= hi * 1.5)
            assert np.all(low_side | high_side), (arm.arm_id, name, x)
            below, above = below + low_side.sum(), above + high_side.sum()
        assert np.all(_drawn_values(arm)["com_fraction"] <= 1.0)  # the centre of mass stays on the link
    assert below > 20 and above > 20  # both sides are drawn
    assert all(_drawn_values(a)["payload_kg"][0] > RANGES.payload_kg[1] for a in arms)  # nothing below 0 kg


def test_the_default_arm_lies_inside_the_ranges():
    p, c = ArmParams(), SimulationConfig()
    default = {"mass_kg": p.mass[0], "length_m": p.length[0], "com_fraction": p.com[0] / p.length[0],
               "viscous": p.viscous[0], "coulomb": p.coulomb[0], "payload_kg": p.payload,
               "bandwidth_rad_s": c.bandwidth_rad_s, "band_low_hz": c.reference_band_hz[0],
               "band_high_hz": c.reference_band_hz[1]}
    for name, value in default.items():
        lo, hi = getattr(RANGES, name)
        assert lo <= value <= hi, name


@pytest.mark.parametrize("change, message", [
    ({"mass_kg": (3.0, 1.0)}, "mass_kg = (3, 1): low is above high"),
    ({"length_m": (-0.1, 0.4)}, "length_m = (-0.1, 0.4): must be > 0"),
    ({"viscous": (0.0, 0.1)}, "viscous = (0, 0.1): must be > 0"),
    ({"payload_kg": (-1.0, 1.0)}, "payload_kg = (-1, 1): must be >= 0"),
    ({"com_fraction": (0.5, 1.2)}, "the centre of mass must lie on the link"),
    ({"band_low_hz": (0.05, 0.4)}, "band_low_hz = (0.05, 0.4) and band_high_hz = (0.3, 0.7): a band could have low"),
    ({"coulomb": (0.1, math.inf)}, "coulomb = (0.1, inf): must be finite"),
    ({"bandwidth_rad_s": (math.nan, 30.0)}, "must be finite"),
])
def test_bad_ranges_are_rejected_in_one_line(change, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")) as err:
        ArmRanges(**change)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("kwargs, message", [
    ({"k": 0}, "number of arms must be a positive integer"),
    ({"joints": 0}, "joints must be a positive integer"),
    ({"outside": True, "beyond": 1.0}, "beyond must be a number > 1"),
    ({"outside": True, "beyond": 3.0}, "drawn 3x outside, a band could have low >= high"),
    ({"outside": True, "ranges": ArmRanges(com_fraction=(0.0, 1.0))}, "com_fraction = (0, 1): no room outside"),
])
def test_bad_draws_are_rejected(kwargs, message):
    args = {"k": 2, "joints": 2, "seed": 0, **kwargs}
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        draw_arms(**args)


def test_torque_limits_come_from_the_arms_own_load():
    for arm in draw_arms(4, 3, seed=2):
        model = PlanarArm(arm.params)
        gravity = np.abs(model.gravity(np.zeros((1, 3)))[0])
        assert arm.torque_limit == torque_limits_for(arm.params, arm.reference_band_hz)
        assert np.all(np.array(arm.torque_limit) >= np.maximum(60.0, 1.5 * gravity))
    assert torque_limits_for(ArmParams(), (0.05, 0.5)) == (60.0,)  # the default arm needs far less than 60 N m


@pytest.mark.parametrize("joints, arms", [(1, 3), (3, 2), (6, 2)])
def test_drawn_arms_track_their_reference_in_normal_runs(joints, arms):
    for arm in draw_arms(arms, joints, seed=11):
        config = arm.config(duration_s=6.0, snr_db=math.inf)
        r = simulate_runs(config, [RunSpec(seed=1), RunSpec(seed=2, index=1)])
        error = np.abs(r.reference - r.true_position)
        saturated = np.abs(r.command) >= config.torque_limits - 1e-9
        assert np.sqrt((error**2).mean()) < 0.05 and error.max() < 0.3, (arm.arm_id, error.max())
        assert saturated.mean() < 0.001, arm.arm_id


def test_the_default_six_joint_arm_could_not():
    """Why drawn arms size their drives: the default 6 x 2 kg x 0.4 m arm saturates at 60 N m."""
    r = simulate_runs(SimulationConfig(duration_s=2.0, joints=6, snr_db=math.inf), [RunSpec(seed=1)])
    assert (np.abs(r.command[0, :, 0]) >= 60.0).mean() > 0.5


def test_a_drawn_arm_becomes_a_config():
    arm = draw_arms(1, 2, seed=3)[0]
    config = arm.config(duration_s=5.0, rate_hz=50.0, snr_db=20.0)
    assert (config.duration_s, config.rate_hz, config.snr_db, config.joints) == (5.0, 50.0, 20.0, 2)
    assert (config.arm, config.arm_id, config.torque_limit) == (arm.params, arm.arm_id, arm.torque_limit)
    assert arm.config(config) == config
    with pytest.raises(ConfigError, match="joints come"):
        arm.config(joints=3)


@pytest.fixture(scope="module")
def drawn_log(tmp_path_factory):
    arm = draw_arms(3, 2, seed=8)[2]
    runs = simulate_runs(arm.config(duration_s=3.0), [RunSpec(get_fault("F6"), fault_joint=1, seed=21, index=4)])
    path = tmp_path_factory.mktemp("drawn") / "F6-sensor-offset-0004.mcap"
    write_run_log(path, runs, 0)
    return arm, path


def test_the_metadata_carries_every_drawn_value(drawn_log):
    arm, path = drawn_log
    with open(path, "rb") as f:
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}[RUN_METADATA]
    assert meta["arm_id"] == arm.arm_id and read_joint_log(path).run["arm_id"] == arm.arm_id
    assert float(meta["payload_kg"]) == arm.payload_kg > 0
    assert tuple(json.loads(meta["reference_band_hz"])) == arm.reference_band_hz
    assert float(meta["bandwidth_rad_s"]) == arm.bandwidth_rad_s
    assert tuple(json.loads(meta["torque_limit"])) == arm.torque_limit
    logged = json.loads(meta["arm"])
    for key in ("mass", "length", "com", "inertia", "viscous", "coulomb", "armature"):
        assert tuple(logged[key]) == getattr(arm.params, key), key
    assert logged["payload"] == arm.payload_kg


def test_regenerating_a_drawn_arms_run_from_its_metadata_is_byte_identical(drawn_log, tmp_path):
    arm, path = drawn_log
    config, spec = config_from_metadata(read_joint_log(path).run)
    assert config == arm.config(duration_s=3.0)
    again = tmp_path / path.name
    write_run_log(again, simulate_runs(config, [spec]), 0)
    assert again.read_bytes() == path.read_bytes()


def test_a_default_run_keeps_the_metadata_it_always_had(tmp_path):
    runs = simulate_runs(SimulationConfig(duration_s=1.0, joints=2), [RunSpec(seed=1)])
    write_run_log(tmp_path / "F10-normal-0000.mcap", runs, 0)
    meta = read_joint_log(tmp_path / "F10-normal-0000.mcap").run
    assert not {"arm_id", "payload_kg", "reference_band_hz"} & set(meta)
    assert meta["torque_limit"] == "60.0" and meta["bandwidth_rad_s"] == "30.0"
    assert set(json.loads(meta["arm"])) == {"mass", "length", "com", "inertia", "viscous", "coulomb", "gravity"}
    assert config_from_metadata(meta)[0] == replace(runs.config, arm=runs.config.arm_params)
