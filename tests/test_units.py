"""Unit tests of the pieces behind the numbers: t-SNE placement, the torque model, the detection delay."""

import numpy as np
import pytest

from diagnose.diagnosis import detection_delay
from diagnose.embeddings import _affinities, place
from diagnose.envelope import windows_beyond
from diagnose.kinds import DEFAULT_FALSE_ALARMS_PER_HOUR
from diagnose.health import (ACTUATOR_CLASSES, BOTH_OFFSETS_LEVEL, FROZEN_CLASSES, ISOLATION, NETWORK_UNSURE, OFFSET_SURE,
                             POINTED_LEVEL, READING_GAIN_SHARE, SIGNATURE_CLASSES, Gaussian, HealthModel, KnownFaults, isolate,
                             misfit_white_level, tail_threshold, verdicts, windows_per_hour)
from diagnose.preprocess import (ACTUATOR_LONG_WINDOWS, NOT_HELD, NOT_POINTED, SIGNATURE_LONG_WINDOWS,
                                 SPLIT_EXPLAINED, TRAINED_READING_OFFSET, Normalizer, Preprocessor, RobotModel,
                                 TorqueModel, actuator_misfits, actuator_scores, actuator_span_scores,
                                 reading_noise_scores)
from replay import FAULTS, N_CLASSES, NORMAL_CLASS, ArmParams, PlanarArm, Resampled, class_index


def test_affinities_are_distributions_with_the_asked_perplexity():
    rng = np.random.default_rng(0)
    d2 = rng.uniform(0, 50, (20, 300))
    for perplexity in (5.0, 30.0):
        p = _affinities(d2, perplexity)
        np.testing.assert_allclose(p.sum(1), 1.0, rtol=1e-9)
        entropy = -(p * np.log(np.where(p > 0, p, 1))).sum(1)
        np.testing.assert_allclose(np.exp(entropy), perplexity, rtol=1e-3)


def test_a_window_lands_inside_the_island_of_its_neighbours():
    rng = np.random.default_rng(1)
    centres = np.array([[0.0] * 8, [10.0] * 8])  # two classes far apart in feature space
    ref = np.concatenate([c + rng.normal(0, 0.3, (50, 8)) for c in centres])
    emb = np.concatenate([rng.normal(-20, 1, (50, 2)), rng.normal(20, 1, (50, 2))])  # their map islands
    maps = {"block1": {"mean": np.zeros(8, np.float32), "std": np.ones(8, np.float32),
                       "reference": ref.astype(np.float32), "embedding": emb.astype(np.float32),
                       "perplexity": 10.0}}
    new = np.stack([centres[0], centres[1], (centres[0] + centres[1]) / 2]) + 0.05
    pos = place(maps, {"block1": new, "other": new})["block1"]
    assert pos.shape == (3, 2)
    assert np.all(pos[0] < -17) and np.all(pos[1] > 17)  # inside the right island
    assert np.all(np.abs(pos[2]) < 21)  # an ambiguous window sits between or on them, never outside


def _resampled(arm: PlanarArm, seconds: float = 30.0, rate: float = 100.0, seed: int = 0,
               effort_offset: float = 0.0, reading_offset: np.ndarray | float = 0.0, noise: float = 0.0,
               reading_gain: np.ndarray | float = 1.0) -> Resampled:
    """A log on a grid whose command is the arm's exact inverse dynamics along a random motion (``noise``
    N m on it); the position reads it ``reading_gain`` [J] times where the arm is, plus ``reading_offset``
    [J] (a sensor fault the loop tracks: the arm moves off the reference)."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * rate)) / rate
    J = arm.n
    amp, freq, phase = rng.uniform(0.1, 0.5, (J, 3)), rng.uniform(0.05, 0.5, (J, 3)), rng.uniform(0, 6.3, (J, 3))
    arg = 2 * np.pi * freq[None] * t[:, None, None] + phase[None]
    q = (amp[None] * np.sin(arg)).sum(-1)
    qd = (amp[None] * 2 * np.pi * freq[None] * np.cos(arg)).sum(-1)
    qdd = np.gradient(qd, 1 / rate, axis=0)  # as the model differentiates the reference velocity
    true, true_d, true_dd = (q - reading_offset) / reading_gain, qd / reading_gain, qdd / reading_gain
    tau = (np.einsum("mkl,ml->mk", arm.inertia(true), true_dd)
           + np.einsum("mkl,ml->mk", arm.coriolis(true, true_d), true_d)
           + arm.gravity(true) + arm.friction(true_d)) + (rng.normal(0, noise, q.shape) if noise else 0.0)
    signals = {"reference": q, "reference_velocity": qd, "position": q, "velocity": qd, "command": tau,
               "effort": tau + effort_offset}
    return Resampled((t * 1e9).astype(np.int64), rate, [f"joint_{i + 1}" for i in range(J)], signals,
                     np.ones((len(t), J), bool), np.full((len(t), J), NORMAL_CLASS))


@pytest.mark.parametrize("joints", [1, 3, 6])
def test_the_regressors_span_a_serial_arms_inverse_dynamics(joints):
    """Coupled joints: fitted on normal runs of an arm, the model predicts its torques on other motions."""
    params = ArmParams.uniform(joints, mass=1.3, length=0.3)
    arm = PlanarArm(ArmParams(params.mass, params.length, tuple(0.4 * v for v in params.length), params.inertia,
                              params.viscous, params.coulomb))
    model = TorqueModel.fit([_resampled(arm, seed=s) for s in range(3)])
    new = _resampled(arm, seed=9, effort_offset=5.0)
    res = model.residuals(new)[2:-2]
    scale = np.abs(new.signals["command"]).max()
    assert res.shape[1:] == (joints, 2) and np.abs(res[..., 0]).max() < 1e-6 * scale
    np.testing.assert_allclose(res[..., 1], 5.0, atol=1e-6 * scale)  # an actuator offset, only in the effort residual
    again = TorqueModel.from_dict(model.to_dict())
    np.testing.assert_allclose(again.residuals(new), model.residuals(new))


def test_one_joints_own_model_misses_the_coupling_the_arm_model_sees():
    arm = PlanarArm(ArmParams.uniform(3, mass=1.3, length=0.3))
    fit = [_resampled(arm, seed=s) for s in range(3)]
    coupled = np.abs(TorqueModel.fit(fit).residuals(_resampled(arm, seed=9))[2:-2, 0, 0]).max()
    alone = [Resampled(r.time_ns, r.rate_hz, r.names[:1], {k: v[:, :1] for k, v in r.signals.items()},
                       r.valid[:, :1], r.labels[:, :1]) for r in fit]  # joint 1 with the others' motion unseen
    test = _resampled(arm, seed=9)
    test1 = Resampled(test.time_ns, test.rate_hz, test.names[:1], {k: v[:, :1] for k, v in test.signals.items()},
                      test.valid[:, :1], test.labels[:, :1])
    single = np.abs(TorqueModel.fit(alone).residuals(test1)[2:-2, 0, 0]).max()
    assert single > 100 * coupled


def test_the_sensor_signature_names_the_joint_of_an_offset_reading_not_the_joints_below_it():
    """A reading 0.05 rad high on joint 2 of 3 moves the links it carries: joints 1 and 2 need the same
    torque change, so neither torque residual names it; the whole arm's residuals do."""
    arm = PlanarArm(ArmParams.uniform(3, mass=1.3, length=0.3))
    model = TorqueModel.fit([_resampled(arm, seed=s, noise=0.2) for s in range(3)])
    window = 200
    normal = model.signature_scores(_resampled(arm, seed=9, noise=0.2), (window,))[0][window - 1:, :, 0]
    faulty = model.signature_scores(_resampled(arm, seed=9, noise=0.2, reading_offset=np.array([0, 0.05, 0])),
                                    (window,))[0][window - 1:, :, 0]
    assert ((normal > 0).sum(1) <= 1).all() and ((faulty > 0).sum(1) <= 1).all()  # one joint at a time
    assert (faulty.argmax(1) == 1).mean() > 0.95
    assert (faulty.max(1) > 3 * normal.max()).mean() > 0.9 and np.median(faulty.max(1)) > 5 * normal.max()
    again = TorqueModel.from_dict(model.to_dict())
    np.testing.assert_allclose(again.signature_scores(_resampled(arm, seed=9), (window,))[0], model.signature_scores(
        _resampled(arm, seed=9), (window,))[0])


def test_over_several_windows_the_signature_finds_a_small_lasting_offset_that_one_window_misses():
    """A reading offset of 0.02 rad: over one window most of its scores stay among normal runs' own,
    over SIGNATURE_LONG_WINDOWS every one is above them, on the offset joint."""
    arm = PlanarArm(ArmParams.uniform(3, mass=1.3, length=0.3))
    model = TorqueModel.fit([_resampled(arm, seed=s, noise=0.2) for s in range(3)])
    window = 200
    spans = (window, SIGNATURE_LONG_WINDOWS * window)
    start = spans[1] - 1  # where both spans are scored
    normal = np.concatenate([model.signature_scores(_resampled(arm, seed=s, noise=0.2), spans)[0][start:].max(1)
                             for s in (9, 10, 11)])
    faulty = model.signature_scores(_resampled(arm, seed=12, noise=0.2, reading_offset=np.array([0, 0.02, 0])),
                                    spans)[0][start:]
    above = faulty.max(1) > normal.max(0)
    assert above[:, 0].mean() < 0.5 and above[:, 1].all()
    assert (faulty[:, :, 1].argmax(1) == 1).all()
    assert (model.signature_scores(_resampled(arm, seed=12), spans)[0][:spans[1] - 1, :, 1] == NOT_HELD).all()


def test_the_sensor_score_is_the_larger_of_the_two_spans_each_over_its_own_threshold():
    health = HealthModel(Gaussian(np.zeros(2, np.float32), np.eye(2, dtype=np.float32)), 1.0, 1.0, {},
                         signature_threshold=10.0, signature_long_threshold=2.0)
    detectors = {"sensor": np.array([5.0, 20.0, 0.0]), "sensor_long": np.array([3.0, 1.0, 0.0])}
    np.testing.assert_allclose(health.sensor_score(detectors), [1.5, 2.0, 0.0])
    again = HealthModel.from_state(*health.state("h"), "h")
    assert again.signature_long_threshold == 2.0
    # the two spans may point at two joints of one arm: only the group's largest stands
    np.testing.assert_allclose(health.sensor_score(detectors, groups=np.array([0, 0, 1])), [0.0, 2.0, 0.0])
    health.signature_long_threshold = None  # a model fitted before the longer span: the window's alone
    np.testing.assert_allclose(health.sensor_score(detectors), [0.5, 2.0, 0.0])


def test_a_detector_is_fitted_only_where_the_logs_held_its_span():
    """Windows before a log holds the longer span (NOT_HELD) do not count; too few that do: no such detector
    (held-out logs shorter than the span would otherwise set its threshold at ~0 and flag every later window)."""
    rng = np.random.default_rng(0)
    f = rng.normal(size=(400, 2)).astype(np.float32)
    short = {"sensor": rng.exponential(0.01, 400), "sensor_long": np.full(400, NOT_HELD)}
    health = HealthModel.fit(f[:200], f[200:], 100.0, 29, detectors_held_out=short)
    assert health.signature_threshold > 0 and health.signature_long_threshold is None
    mixed = dict(short, sensor_long=np.r_[np.full(200, NOT_HELD), rng.exponential(0.01, 200)])
    again = HealthModel.fit(f[:200], f[200:], 100.0, 29, detectors_held_out=mixed)
    assert again.signature_long_threshold == HealthModel.fit(f[:200], f[200:], 100.0, 29, detectors_held_out=dict(
        short, sensor_long=mixed["sensor_long"][200:])).signature_long_threshold


def test_the_signature_speaks_only_where_the_arms_own_detectors_are_silent():
    """An actuator fault disturbs the whole arm's torques, which can read as another joint's sensor fault:
    where a joint's own detectors flag the arm, the signature is left out of that arm's scores."""
    health = HealthModel(Gaussian(np.zeros(2, np.float32), np.eye(2, dtype=np.float32)), 1.0, 1.0, {},
                         signature_threshold=10.0)
    features = np.array([[0, 0], [0, 0], [3, 0], [0, 0]], np.float32)  # joint 1 of time 1: 9 / 2 = 4.5
    signature = np.array([0.0, 50.0, 0.0, 50.0])
    groups = np.array([0, 0, 1, 1])
    detectors = {"sensor": signature}
    np.testing.assert_allclose(health.score(features, detectors=detectors, groups=groups), [0, 5, 4.5, 0])
    np.testing.assert_allclose(health.score(features, detectors=detectors), [0, 5, 4.5, 5])  # no arm: each alone
    # the actuator detector is a joint's own: loud on joint 0 of time 0, it silences that arm's signature
    health.actuator_threshold = 0.1
    detectors["actuator"] = np.array([0.3, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(health.score(features, detectors=detectors, groups=groups), [3, 0, 4.5, 0])


def test_a_reading_faults_coupling_on_other_joints_gives_the_signature_its_say_back():
    """A sensor fault on joint 2 moves the links: joint 0's own features flag it while the network calls it normal,
    which silenced the arm's signature. The signature locating joint 2 makes joint 2 the fault, joint 0 normal;
    not where joint 0 shows a fault of its own (the network names one, or its reading is frozen)."""
    health = HealthModel(Gaussian(np.zeros(2, np.float32), np.eye(2, dtype=np.float32)), 1.0, 1.0, {},
                         signature_threshold=10.0)
    features = np.array([[3, 0], [0, 0], [0, 0]], np.float32)  # joint 0 flagged by its features (9 / 2 = 4.5)
    detectors, groups = {"sensor": np.array([0.0, 0.0, 50.0])}, np.zeros(3, int)
    proba = np.full((3, 10), 0.01, np.float32)
    proba[:, NORMAL_CLASS] = 0.9
    proba[2, 5] = 0.05  # on joint 2 the network ranks F6 first among the faults
    assert health.score(features, detectors=detectors, groups=groups).tolist() == [4.5, 0, 0]  # silenced
    score, verdict = verdicts(proba, features, health, None, groups=groups, detectors=detectors)
    assert verdict.tolist() == [NORMAL_CLASS, NORMAL_CLASS, 5] and score[2] == 5.0
    frozen = np.array([2.0, 0.0, 0.0])  # joint 0's reading still while its reference moves 0.02 rad
    assert verdicts(proba, features, health, None, groups=groups, detectors=detectors, frozen_score=frozen)[1].tolist(
        ) == [class_index("F8"), NORMAL_CLASS, NORMAL_CLASS]  # the frozen reading is the fault, stuck or zero
    proba[0, NORMAL_CLASS], proba[0, 1] = 0.01, 0.9  # the network names an actuator gain on joint 0
    assert verdicts(proba, features, health, None, groups=groups, detectors=detectors)[1].tolist() == [
        1, NORMAL_CLASS, NORMAL_CLASS]


def test_beyond_the_calibrated_reference_the_features_alone_flag_nothing():
    """A window whose reference leaves the calibration's range (or top speed) by more than the margin is judged
    without the features (their far vector is the new motion's); the physics detectors still flag it."""
    envelope = {"position": "reference", "velocity": "reference_velocity", "low": [0.0, -1.0], "high": [1.0, 1.0],
                "speed": [1.0, 2.0]}
    channels = ("position", "reference", "reference_velocity")
    x = np.zeros((4, 3, 5), np.float32)
    x[0, 1] = 1.04  # joint 0: within the 5 % margin of its range
    x[1, 1, 2] = 1.06  # joint 0: one sample beyond
    x[2, 2, -1] = -2.2  # joint 1: faster than 2 rad/s by more than 5 %
    x[3, 1] = -1.05  # joint 1: within its margin (0.1 rad)
    joints = np.array([0, 0, 1, 1])
    assert windows_beyond(envelope, channels, x, joints).tolist() == [False, True, True, False]
    assert windows_beyond(dict(envelope, position="position"), channels, x, joints) is None  # a fault moves that
    assert windows_beyond(envelope, channels, x, None) is None and windows_beyond({}, channels, x, joints) is None
    health = HealthModel(Gaussian(np.zeros(2, np.float32), np.eye(2, dtype=np.float32)), 1.0, 1.0, {},
                         actuator_threshold=1.0)
    features = np.full((4, 2), 3.0, np.float32)  # far from normal: score 9
    actuator = np.array([0.0, 0.0, 2.0, 0.0])
    beyond = np.array([False, True, True, False])
    np.testing.assert_allclose(health.score(features, detectors={"actuator": actuator}, beyond=beyond), [9, 0, 2, 9])
    # nor do they silence the arm's sensor signature there, nor judge the reach of the class named
    health.signature_threshold = 10.0
    groups, signature = np.array([0, 0, 1, 1]), np.array([0.0, 50.0, 0.0, 0.0])
    detectors = {"actuator": np.zeros(4), "sensor": signature}
    far_on_joint_0 = np.array([[3, 3], [0, 0], [0, 0], [0, 0]], np.float32)
    assert health.score(far_on_joint_0, detectors=detectors, groups=groups)[1] == 0  # joint 0's features silence it
    assert health.score(far_on_joint_0, detectors=detectors, groups=groups,
                        beyond=np.array([True, False, False, False]))[1] == 5  # joint 0 beyond: they do not
    proba = np.full((4, 10), 0.01, np.float32)
    proba[:, 1] = 0.91  # F2 actuator gain
    known = KnownFaults(Gaussian(np.zeros((10, 2), np.float32), np.eye(2, dtype=np.float32)), np.full(10, 1.0, np.float32))
    detectors = {"actuator": np.array([0.0, 2.0, 2.0, 0.0])}
    _, verdict = verdicts(proba, features, health, known, detectors=detectors)
    assert verdict.tolist() == [10, 10, 10, 10]  # every window far from F2's reach: unknown
    _, verdict = verdicts(proba, features, health, known, detectors=detectors, beyond=np.array([False, True, False, False]))
    assert verdict.tolist() == [10, 1, 10, 10]  # beyond, flagged by its actuator detector: named F2


def test_an_actuator_offset_with_the_joints_sensor_signature_is_both_offsets():
    """The network reads one joint and names F1; a sensor fault of the same joint in the arm's residuals makes it F5."""
    health = HealthModel(Gaussian(np.zeros(2, np.float32), np.eye(2, dtype=np.float32)), 1.0, 1.0, {},
                         signature_threshold=10.0)
    proba = np.full((4, 10), 0.01, np.float32)
    proba[:, 0] = 0.91  # F1 actuator offset
    features = np.full((4, 2), 3.0, np.float32)  # flagged by the features alone (score 9)
    _, verdict = verdicts(proba, features, health, None, detectors={"sensor": np.array([0.0, 4.0, 7.0, 20.0])})
    assert 0.4 < BOTH_OFFSETS_LEVEL < 0.7  # naming a flagged window needs less than flagging it (score 1)
    assert verdict.tolist() == [0, 0, 4, 4]  # F1, F1, F5, F5


def test_the_offset_evidence_weighs_a_reading_offset_of_both_offsets_size_against_none_on_each_joint():
    """Where a joint reads F5's offset too high, the evidence on that joint is for it; where the reading is right
    (an actuator offset leaves the arm's torques alone) or offset by a fifth of that, against it."""
    arm = PlanarArm(ArmParams.uniform(3, mass=3.0, length=0.5))
    model = TorqueModel.fit([_resampled(arm, seed=s, noise=0.2) for s in range(3)])
    window = 200

    def evidence(**fault):
        ev = model.signature_scores(_resampled(arm, seed=12, noise=0.2, **fault), (window,))[2]
        assert (ev[:window - 1] == 0).all()  # before the log holds a window: no say
        return ev[window - 1:]

    for fault in ({}, {"effort_offset": 5.0}):
        ev = evidence(**fault)
        assert (ev < 0).all() and (np.median(ev, 0) < -OFFSET_SURE).all()
    for joint in (1, 2):
        assert np.median(evidence(reading_offset=TRAINED_READING_OFFSET * np.eye(3)[joint])[:, joint]) > OFFSET_SURE
    assert np.quantile(evidence(reading_offset=TRAINED_READING_OFFSET * np.eye(3)[1])[:, 1], 0.05) > OFFSET_SURE
    assert np.median(evidence(reading_offset=0.2 * TRAINED_READING_OFFSET * np.eye(3)[1])[:, 1]) < -OFFSET_SURE


def test_both_offsets_are_the_actuators_alone_where_the_offset_evidence_is_sure_the_reading_is_not_offset():
    """The network reads one joint and the sensor score may be the arm's echo of an actuator's offset: where the
    arm's torques are sure the reading is not offset, a window named F5 is F1; elsewhere the network and the score
    name it (not F5 for evidence of an offset: an actuator offset's onset jolts the arm like one)."""
    health = HealthModel(Gaussian(np.zeros(2, np.float32), np.eye(2, dtype=np.float32)), 1.0, 1.0, {},
                         signature_threshold=10.0)
    proba = np.full((6, 10), 0.01, np.float32)
    proba[:3, 0] = proba[3:, 4] = 0.91  # F1 on the first three, F5 on the others
    features = np.full((6, 2), 3.0, np.float32)  # flagged by the features alone (score 9)
    detectors = {"sensor": np.array([0.0, 7.0, 0.0, 0.0, 0.0, 0.0])}  # the second F1's score: F5 by the level
    evidence = OFFSET_SURE * np.array([2.0, -2.0, 0.5, 2.0, -2.0, -0.5])
    assert verdicts(proba, features, health, None, detectors=detectors)[1].tolist() == [0, 4, 0, 4, 4, 4]
    _, verdict = verdicts(proba, features, health, None, detectors=detectors, offset_evidence=evidence)
    assert verdict.tolist() == [0, 0, 0, 4, 0, 4]
    _, verdict = verdicts(proba, features, health, None, offset_evidence=evidence)  # one joint: the network's
    assert verdict.tolist() == [0, 0, 0, 4, 4, 4]


def test_the_signatures_split_tells_a_readings_gain_from_its_offset():
    """On the joint the signature points at, the gain's signature alone explains more than the offset's alone
    where the reading is scaled, less where it is offset, on either joint."""
    arm = PlanarArm(ArmParams.uniform(3, mass=1.3, length=0.3))
    model = TorqueModel.fit([_resampled(arm, seed=s, noise=0.2) for s in range(3)])
    window = 200
    for joint in (0, 1):
        fault = np.eye(3)[joint]
        for kind, log in (("offset", _resampled(arm, seed=12, noise=0.2, reading_offset=0.05 * fault)),
                          ("gain", _resampled(arm, seed=12, noise=0.2, reading_gain=1 - 0.2 * fault))):
            scores, gain, _ = model.signature_scores(log, (window,))
            scores, gain = scores[window - 1:, :, 0], gain[window - 1:]
            on_joint = scores.argmax(1) == joint
            assert on_joint.mean() > 0.75
            gain_named = gain[on_joint, joint] > READING_GAIN_SHARE
            assert gain_named.mean() > 0.85 if kind == "gain" else gain_named.mean() < 0.15
            assert (gain[np.arange(len(gain)), (joint + 1) % 3][on_joint] == NOT_POINTED).all()  # off the joint
            assert (model.signature_scores(log, (window,))[1][:window - 1] == NOT_POINTED).all()  # before a window


def test_the_signatures_split_names_a_single_joints_reading_fault_where_it_explains_the_residual():
    """One joint: no detector, but where the signature explains more of the torque residual than it leaves, its
    split tells the reading's gain from its offset."""
    arm = PlanarArm(ArmParams.uniform(1, mass=3.0, length=0.6))
    model = TorqueModel.fit([_resampled(arm, seed=s, noise=0.2) for s in range(3)])
    window = 200
    for kind, log in (("offset", _resampled(arm, seed=12, noise=0.2, reading_offset=0.1)),
                      ("gain", _resampled(arm, seed=12, noise=0.2, reading_gain=0.8))):
        scores, gain, _ = model.signature_scores(log, (window,))
        explained = scores[window - 1:, 0, 0] > 1
        assert explained.mean() > 0.25
        gain_named = gain[window - 1:, 0][explained] > READING_GAIN_SHARE
        assert gain_named.mean() > 0.95 if kind == "gain" else gain_named.mean() < 0.05


def test_a_reading_fault_is_named_offset_or_gain_by_the_signature_on_the_joint_it_points_at():
    health = HealthModel(Gaussian(np.zeros(2, np.float32), np.eye(2, dtype=np.float32)), 1.0, 1.0, {},
                         signature_threshold=10.0)
    proba = np.full((4, 10), 0.01, np.float32)
    proba[:, 5] = 0.91  # F6 sensor offset, as the network ranks it
    features = np.full((4, 2), 3.0, np.float32)  # flagged by the features alone (score 9)
    sensor, gain = np.array([NOT_HELD, 4.0, 4.0, 20.0]), np.array([NOT_POINTED, 0.9, 0.2, 0.7])
    _, verdict = verdicts(proba, features, health, None, detectors={"sensor": sensor}, gain_share=gain)
    assert verdict.tolist() == [5, 6, 5, 6]  # F6 where the signature points elsewhere; else its split: F7, F6, F7
    proba[:, [5, 6]] = proba[:, [6, 5]]  # the network ranks F7 first: its name where not pointed at, else the same
    assert verdicts(proba, features, health, None, detectors={"sensor": sensor}, gain_share=gain)[1].tolist() == [
        6, 6, 5, 6]


def test_without_the_signatures_detector_its_split_names_a_reading_fault_only_where_the_network_is_unsure():
    """One joint: the network reads the joint's whole residual and names a reading's offset or gain itself, but
    where its odds between the two are below NETWORK_UNSURE the signature's split decides."""
    health = HealthModel(Gaussian(np.zeros(2, np.float32), np.eye(2, dtype=np.float32)), 1.0, 1.0, {})
    proba = np.full((4, 10), 0.01, np.float32)
    sure, unsure = 1.5 * NETWORK_UNSURE / (1 - NETWORK_UNSURE), 1.2  # F6's odds against F7
    proba[:, 6] = 0.05
    proba[:, 5] = 0.05 * np.array([sure, sure, unsure, unsure])  # F6 ranked first by the network everywhere
    features = np.full((4, 2), 3.0, np.float32)
    gain = np.array([0.1, 0.9, 0.1, 0.9])
    _, verdict = verdicts(proba, features, health, None, detectors={}, gain_share=gain)
    assert verdict.tolist() == [5, 5, 5, 6]  # the network's F6 where it is sure; the split's where it is not
    # an arm of several joints whose health check has no signature threshold (too few held-out windows): no split
    dropped = verdicts(proba, features, health, None, detectors={"sensor": np.full(4, 5.0)}, gain_share=gain)[1]
    assert dropped.tolist() == [5, 5, 5, 5]


def test_the_actuator_detector_reads_an_offset_and_a_gain_that_the_samples_hide():
    """Effort minus command is the effort sensor's noise on a healthy actuator: over a window an offset or a gain
    of a fraction of that noise stands out, on a command of any scale; the scores depend on neither's units."""
    rng = np.random.default_rng(5)
    n, length = 400, 216
    t = np.arange(length) / 100.0
    command = 80.0 * np.sin(2 * np.pi * rng.uniform(0.05, 0.5, (n, 1)) * t + rng.uniform(0, 6, (n, 1))) + 40.0
    noise = 25.0 * rng.standard_normal((n, length))
    normal = actuator_scores(noise, command)
    offset = actuator_scores(noise + 10.0, command)  # 0.4 noise std
    gain = actuator_scores(noise - 0.2 * command, command)  # a gain of 0.8
    tail = np.quantile(normal, 0.99)
    assert tail < 0.05 and (offset > tail).mean() > 0.9 and (gain > tail).mean() > 0.9
    np.testing.assert_allclose(actuator_scores(7 * noise, 3 * command), normal, rtol=1e-6)
    assert np.isfinite(actuator_scores(np.zeros((2, length)), np.full((2, length), 30.0))).all()  # at rest, exact


def test_over_several_windows_the_actuator_detector_finds_a_small_lasting_offset_that_one_window_misses():
    """An actuator offset of a fifth of the effort sensor's noise: over one window its scores stay among a normal
    log's own, over ACTUATOR_LONG_WINDOWS every one is above them; the span's score is the window's formula."""
    rng = np.random.default_rng(6)
    window, samples = 216, 20_000
    span = ACTUATOR_LONG_WINDOWS * window
    t = np.arange(samples)[:, None] / 100.0
    command = 80.0 * np.sin(2 * np.pi * np.array([0.11, 0.37]) * t) + 40.0  # two joints
    normal, faulty = (command + 25.0 * rng.standard_normal(command.shape) + offset for offset in (0.0, 5.0))
    spans = {n: (actuator_span_scores(normal, command, n), actuator_span_scores(faulty, command, n))
             for n in (window, span)}
    for n, (normal_scores, faulty_scores) in spans.items():
        assert (normal_scores[:n - 1] == NOT_HELD).all() and (normal_scores[n - 1:] >= 0).all()
        end = 5_000  # the span ending there is the window formula's over those samples
        np.testing.assert_allclose(faulty_scores[end, 1], actuator_scores(
            (faulty - command)[end - n + 1:end + 1, 1][None], command[end - n + 1:end + 1, 1][None])[0], rtol=1e-6)
    start = span - 1  # where both spans are scored
    (normal_w, faulty_w), (normal_l, faulty_l) = ((a[start:], b[start:]) for a, b in spans.values())
    assert (faulty_w > normal_w.max(0)).mean() < 0.5 and (faulty_l > normal_l.max(0)).all()


def test_the_actuator_score_is_the_larger_of_the_two_spans_each_over_its_own_threshold():
    health = HealthModel(Gaussian(np.zeros(2, np.float32), np.eye(2, dtype=np.float32)), 1.0, 1.0, {},
                         actuator_threshold=0.1, actuator_long_threshold=0.02)
    detectors = {"actuator": np.array([0.05, 0.3, 0.01]), "actuator_long": np.array([0.03, 0.01, NOT_HELD])}
    np.testing.assert_allclose(health.actuator_score(detectors), [1.5, 3.0, 0.1])
    assert HealthModel.from_state(*health.state("h"), "h").actuator_long_threshold == 0.02
    health.actuator_long_threshold = None  # a model fitted before the longer span: the window's alone
    np.testing.assert_allclose(health.actuator_score(detectors), [0.5, 3.0, 0.1])


def test_the_longer_actuator_spans_threshold_is_no_lower_than_white_noise_would_set_it():
    """Over ACTUATOR_LONG_WINDOWS windows white noise's ratio is the window's over that many: held-out windows that
    set it lower (few of them, or a model error that adds up over the span) do not make it sharper."""
    rng = np.random.default_rng(1)
    f = rng.normal(size=(400, 2)).astype(np.float32)
    held_out = {"actuator": rng.exponential(0.05, 400), "actuator_long": rng.exponential(0.001, 400)}
    health = HealthModel.fit(f[:200], f[200:], 100.0, 29, detectors_held_out=held_out)
    assert health.actuator_long_threshold == pytest.approx(health.actuator_threshold / ACTUATOR_LONG_WINDOWS)
    held_out["actuator_long"] = rng.exponential(0.05, 400)  # as spread as the window's: its own tail
    health = HealthModel.fit(f[:200], f[200:], 100.0, 29, detectors_held_out=held_out)
    assert health.actuator_long_threshold > 2 * health.actuator_threshold / ACTUATOR_LONG_WINDOWS


def test_an_actuator_faults_windows_fit_its_delivery_and_a_dead_zones_do_not():
    """The misfit of a window to what an actuator fault of the ten delivers is about chi-square of two degrees of
    freedom on that fault's windows, a window across its onset included, and 0 where a stuck or dead actuator
    delivers an exact constant; a dead zone's windows and a gain of 0.5 read far beyond, whatever class they are
    named; a healthy actuator (the normal class) is measured the same way; a reading's fault has no misfit."""
    rng = np.random.default_rng(4)
    windows, length = 500, 216
    t = np.arange(length) / 100.0
    frequency, phase = rng.uniform(0.2, 0.8, (windows, 1)), rng.uniform(0, 6.3, (windows, 1))
    command = 20.0 + 30.0 * np.sin(2 * np.pi * frequency * t + phase)
    noise = 3.0 * rng.standard_normal(command.shape)
    f1, f2, f3, f4 = (class_index(k) for k in ("F1", "F2", "F3", "F4"))
    cases = {"normal": (command + noise, NORMAL_CLASS), "offset": (command + 5.0 + noise, f1),
             "gain": (0.8 * command + noise, f2),
             "offset onset": (np.where(t > 1.2, command + 5.0, command) + noise, f1),
             "dead onset": (np.where(t > 0.7, 0.0, command + noise), f4),
             "stuck": (np.full_like(command, 30.0), f3), "dead": (np.zeros_like(command), f4)}
    for name, (delivered, cls) in cases.items():
        misfit = actuator_misfits(delivered - command, command, np.full(windows, cls))
        if name in ("stuck", "dead"):  # exact constants: no rounding's misfit
            assert np.abs(misfit).max() < 1e-3, name
        else:
            assert np.median(misfit) < 2.0 and np.quantile(misfit, 0.99) < misfit_white_level(1e-3), name
    dead_zone = np.sign(command) * np.maximum(np.abs(command) - 2.0, 0.0) + noise
    for delivered in (dead_zone, 0.5 * command + noise):
        nearest = np.min([actuator_misfits(delivered - command, command, np.full(windows, k))
                          for k in np.flatnonzero(ACTUATOR_CLASSES)], axis=0)
        assert np.median(nearest) > 3 * misfit_white_level(1e-3)
    reading = class_index("F6")  # no actuator model: no misfit
    assert np.isnan(actuator_misfits(noise, command, np.full(windows, reading))).all()


def test_a_window_named_an_actuator_fault_unlike_what_it_delivers_is_unknown():
    """Where a flagged window's misfit to the actuator fault it is named is over its threshold, the verdict is an
    unknown fault; below it, or for a class of the reading, or unflagged, the verdict stands. The threshold is set on
    held-out normal windows' misfit to a healthy actuator, no lower than white noise's."""
    rng = np.random.default_rng(2)
    f = rng.normal(size=(600, 4)).astype(np.float32)
    health = HealthModel.fit(f[:300], f[300:], 100.0, 29, misfit_held_out=rng.chisquare(2, 300))
    p = DEFAULT_FALSE_ALARMS_PER_HOUR / windows_per_hour(100.0, 29)  # the false alarms' rate a window
    assert health.actuator_misfit_threshold >= misfit_white_level(p) > 20 and health.actuator_threshold is None
    assert HealthModel.from_state(*health.state("h"), "h").actuator_misfit_threshold == health.actuator_misfit_threshold
    gain, offset = class_index("F2"), class_index("F6")
    proba = np.zeros((4, N_CLASSES))
    proba[[0, 1], gain] = proba[2, offset] = proba[3, NORMAL_CLASS] = 1.0
    far = np.full((4, 4), 50.0, np.float32)  # every window but the last flagged by its features
    far[3] = 0.0
    asked = []

    def misfit(rows, classes):  # the first window delivers as F2 does, the others do not
        asked.append(rows.tolist())
        return np.where(rows == 0, 1.0, 1e3)

    _, verdict = verdicts(proba, far, health, None, misfit=misfit)
    assert verdict.tolist() == [gain, N_CLASSES, offset, NORMAL_CLASS]
    assert asked == [[0, 1]]  # asked for the flagged windows named an actuator fault alone


def test_a_flagged_actuator_fault_is_named_by_the_delivery_its_effort_fits_and_known_whatever_its_features_read():
    """Where the actuator detector flags a window, the actuator fault whose delivery fits its effort best names it,
    the network choosing between faults of one delivery (an offset alone or with the reading's, F1 and F5); such a
    window is a known fault even where its features are beyond every class's reach (an uncalibrated arm's network
    reads an actuator gain as normal), and an effort no fault of the ten delivers stays unknown."""
    rng = np.random.default_rng(3)
    t = np.arange(216) / 100.0
    command = 20.0 + 30.0 * np.sin(2 * np.pi * np.array([[0.3], [0.5], [0.4], [0.6]]) * t)
    effort = np.stack([0.8 * command[0], command[1] + 5.0, 0.5 * command[2], command[3] + 5.0])
    effort += 3.0 * rng.standard_normal(effort.shape)
    f1, f2, f3, f5 = (class_index(k) for k in ("F1", "F2", "F3", "F5"))
    proba = np.full((4, N_CLASSES), 0.01, np.float32)
    proba[0, [NORMAL_CLASS, f1]] = 0.8, 0.1  # the network: normal, then F1
    proba[1, [f5, f1]] = 0.6, 0.3
    proba[2, f3] = 0.9
    proba[3, [f2, f1, f5]] = 0.7, 0.2, 0.05
    health = HealthModel(Gaussian(np.zeros(2, np.float32), np.eye(2, dtype=np.float32)), 1.0, 1.0, {},
                         actuator_threshold=1.0, actuator_misfit_threshold=20.0)
    far = np.full((4, 2), 3.0, np.float32)  # beyond the reach of every class below
    known = KnownFaults(Gaussian(np.zeros((N_CLASSES, 2), np.float32), np.eye(2, dtype=np.float32)),
                        np.ones(N_CLASSES, np.float32))

    def misfit(rows, classes):
        return actuator_misfits((effort - command)[rows], command[rows], classes)

    detectors = {"actuator": np.full(4, 2.0)}
    _, verdict = verdicts(proba, far, health, known, detectors=detectors, misfit=misfit)
    assert verdict.tolist() == [f2, f5, N_CLASSES, f1]
    _, verdict = verdicts(proba, far, health, known, detectors={"actuator": np.zeros(4)}, misfit=misfit)
    assert verdict.tolist() == [N_CLASSES] * 4  # unflagged: the features' reach has its say


def test_a_reading_noisier_over_a_span_than_over_its_window_scores_high_and_one_jump_does_not():
    """The noise score is a ratio within each window: white noise scores the same at any level; a burst of noise
    four times as loud over a fifth of a second scores several times more; one jump (a reading zeroed) or one outlying
    sample does not; a reading frozen for the whole window scores 0, and one frozen from halfway scores as its moving
    half does."""
    rng = np.random.default_rng(3)
    noise = 0.1 * rng.normal(size=(400, 216))
    normal = reading_noise_scores(noise)
    np.testing.assert_allclose(reading_noise_scores(7 * noise + 0.5), normal, rtol=1e-6)  # no unit, no offset
    burst = noise.copy()
    burst[:, 100:120] *= 4
    jump, outlier, frozen, half = noise.copy(), noise.copy(), noise.copy(), noise.copy()
    jump[:, 150:] = 0.0 + 1e-9 * rng.normal(size=(400, 66))  # the reading zeroed (with a trace of noise) 1 rad away
    jump[:, :150] += 1.0
    outlier[:, 80] += 3.0  # 30 noise deviations
    frozen[:] = 0.3
    half[:, 108:] = half[:, 107:108]  # stuck from halfway
    top = np.quantile(normal, 0.99)
    assert 2 < np.median(normal) < 4 and top < 8
    assert np.median(reading_noise_scores(burst)) > 2 * top
    assert np.quantile(reading_noise_scores(outlier), 0.99) < 1.5 * top  # (its span keeps the noise's largest)
    assert (reading_noise_scores(frozen) == 0).all()
    assert np.quantile(reading_noise_scores(half), 0.99) < 1.5 * top
    assert np.quantile(reading_noise_scores(jump[:, :200]), 0.99) < 3 * top  # the zeroed part's trace is its own
    assert (reading_noise_scores(noise[:, :6]) == 0).all()  # shorter than a span (of 4 samples + 1) and its ends


def test_a_reading_resampled_to_twice_its_rate_scores_its_noise_as_at_its_own_rate():
    """Noise sampled at 50 Hz and interpolated onto a 100 Hz grid as ``resample`` does (every other grid sample
    midway between two of the log's; windows starting on either), scored with the log's step of 2 grid samples,
    scores as windows of the same time at its own rate score: normal, with a burst, with an outlying sample. Scored
    sample by sample, as before the step, the interpolation's near-nil second differences made most normal windows
    score above the 99th percentile of the log's own (and calibration on simulated 50 Hz logs set a threshold ten
    times as high as on 100 Hz ones)."""
    rng = np.random.default_rng(4)
    own = 0.1 * rng.normal(size=(400, 109))  # 2.18 s at 50 Hz
    grid = np.stack([np.interp(np.arange(217) * 0.01, np.arange(109) * 0.02, row) for row in own])
    burst, outlier = own.copy(), own.copy()
    burst[:, 50:60] *= 4  # 0.2 s
    outlier[:, 40] += 3.0
    top = np.quantile(reading_noise_scores(own), 0.99)
    for windows in (grid[:, :216], grid[:, 1:]):  # starting on a sample of the log, or midway
        assert np.quantile(reading_noise_scores(windows, step=2), 0.99) < 1.5 * top
        loud, odd = windows.copy(), windows.copy()
        loud[:, 100:120] *= 4
        odd[:, 80] += 3.0
        assert np.median(reading_noise_scores(loud, step=2)) > max(0.8 * np.median(reading_noise_scores(burst)), top)
        own_odd = np.quantile(reading_noise_scores(outlier), 0.99)
        assert np.quantile(reading_noise_scores(odd, step=2), 0.99) < 1.5 * own_odd
        assert np.median(reading_noise_scores(windows)) > top  # step 1: most normal windows above the 99th percentile


def test_a_noisy_reading_is_an_unknown_fault_of_its_own_joint():
    """A window whose reading's noise is over its threshold is a fault, and unknown whatever the network names (none
    of the ten changes a reading's noise); in its arm's group the noisy joint keeps its fault and another joint
    flagged louder by its features is its coupling. The threshold is fitted on held-out windows and saved."""
    rng = np.random.default_rng(4)
    f = rng.normal(size=(600, 2)).astype(np.float32)
    health = HealthModel.fit(f[:300], f[300:], 100.0, 76, detectors_held_out={"noise": 3 + rng.exponential(size=300)})
    assert 3 < health.noise_threshold < 30
    assert HealthModel.from_state(*health.state("h"), "h").noise_threshold == health.noise_threshold
    health.noise_threshold = 10.0
    proba = np.full((3, N_CLASSES), 0.01, np.float32)
    proba[:, class_index("F6")] = 0.9  # the network names a reading's offset everywhere
    features = np.zeros((3, 2), np.float32)
    features[1] = 20.0  # joint 1 flagged by its features, far louder than the noise on joint 0
    detectors = {"noise": np.array([12.0, 3.0, 3.0])}
    score, verdict = verdicts(proba, features, health, None, detectors=detectors)
    assert score[0] == pytest.approx(1.2) and verdict.tolist() == [N_CLASSES, class_index("F6"), NORMAL_CLASS]
    _, verdict = verdicts(proba, features, health, None, groups=np.zeros(3, int), detectors=detectors)
    assert verdict.tolist() == [N_CLASSES, NORMAL_CLASS, NORMAL_CLASS]
    health.noise_threshold = None  # a model fitted before the detector: no say
    assert verdicts(proba, features, health, None, detectors=detectors)[1].tolist() == [
        NORMAL_CLASS, class_index("F6"), NORMAL_CLASS]


def _with_effort(res: Resampled, command: np.ndarray, effort: np.ndarray) -> Resampled:
    return Resampled(res.time_ns, res.rate_hz, res.names, {**res.signals, "command": command, "effort": effort},
                     res.valid, res.labels)


COMMANDED = ("position", "velocity", "effort", "reference", "reference_velocity", "command")  # raw channels


@pytest.mark.parametrize("robot", ["simulated", "amperes", "gravity compensated"])
def test_the_actuator_map_puts_the_command_in_the_effort_sensors_terms(robot):
    """What a real robot logs: a simulator's effort is the command delivered; a UR's effort is motor current
    (A) against a torque command; a Franka's measured torque carries the gravity its desired torque leaves to
    the robot. Fitted on normal logs, the map leaves only the effort sensor's noise (on the simulated arm it
    is the identity), and an actuator that delivers half what it is asked stands out of the actuator
    detector as on the simulated arms."""
    arm = PlanarArm(ArmParams.uniform(3, mass=1.3, length=0.3))
    rng = np.random.default_rng(3)
    sensor_noise = 0.2 / 0.12 if robot == "amperes" else 0.2

    def log(seed, delivered=1.0):
        res = _resampled(arm, seed=seed, noise=0.3)  # command: the arm's torque and the loop's feedback
        tau = res.signals["command"]
        command, effort = {"simulated": (tau, tau), "amperes": (tau, tau / 0.12),
                           "gravity compensated": (tau - arm.gravity(res.signals["position"]), tau)}[robot]
        effort = effort * np.array([1.0, delivered, 1.0]) + sensor_noise * rng.standard_normal(tau.shape)
        return _with_effort(res, command, effort)

    fit = [log(s) for s in range(3)]
    model = RobotModel.from_dict(RobotModel.fit(fit, COMMANDED).to_dict())
    assert (model.actuator is None) == (robot == "simulated")
    if robot == "amperes":
        np.testing.assert_allclose(model.actuator.gain, 1 / 0.12, rtol=0.02)
    test = log(9)
    left = test.signals["effort"] - model.prepare(test).signals["command"]
    assert np.abs(left[2:-2].std(0) / sensor_noise - 1).max() < 0.1  # the sensor's noise, nothing else
    if robot != "simulated":  # as logged, the command is another quantity
        assert (test.signals["effort"] - test.signals["command"]).std(0).min() > 3 * sensor_noise
    window = 216

    def scores(res):  # joint 2's actuator detector over consecutive windows
        cmd, eff = res.signals["command"][:, 1], res.signals["effort"][:, 1]
        cut = slice(2, 2 + window * ((len(cmd) - 4) // window))
        return actuator_scores((eff - cmd)[cut].reshape(-1, window), cmd[cut].reshape(-1, window))

    assert scores(model.prepare(log(11, delivered=0.5))).min() > 10 * scores(model.prepare(test)).max()


def test_a_robot_model_saved_before_the_actuator_map_takes_the_command_as_logged():
    arm = PlanarArm(ArmParams.uniform(3, mass=1.3, length=0.3))
    fit = [_with_effort(r, r.signals["command"], r.signals["command"] / 0.12) for r in
           (_resampled(arm, seed=s, noise=0.3) for s in range(3))]
    saved = RobotModel.fit(fit, COMMANDED).to_dict()
    assert saved["actuator"] is not None
    del saved["actuator"]
    assert RobotModel.from_dict(saved).prepare(fit[0]) is fit[0]


def test_a_heavy_tail_is_extrapolated_as_one_and_an_exponential_one_as_before():
    """The signature's ratio has a power-law tail: an exponential fit puts its threshold far too low."""
    rng = np.random.default_rng(3)
    pareto, p = rng.pareto(4.0, 20000), 1e-5  # P(X > x) = (1 + x)^-4
    true = p ** -0.25 - 1
    heavy, report = tail_threshold(pareto, p, heavy=True)
    assert tail_threshold(pareto, p)[0] < 0.4 * true and abs(heavy / true - 1) < 0.25 and report["tail_shape"] > 0.15
    exponential = rng.exponential(1.0, 20000)  # its shape comes out near 0: the same threshold
    assert tail_threshold(exponential, p, heavy=True)[0] == pytest.approx(tail_threshold(exponential, p)[0], rel=0.2)


def test_detection_delay_counts_from_the_onset_to_the_first_right_verdict():
    end_s = np.arange(10, dtype=float)  # windows ending at 0, 1, ..., 9 s
    verdicts = np.array([9, 9, 9, 9, 2, 5, 5, 5, 5, 5])  # wrong class at 4 s, the right one from 5 s
    assert detection_delay(verdicts, end_s, 5, 3.5) == pytest.approx(1.5)
    early = np.array([5, 9, 9, 9, 9, 5, 5, 5, 5, 5])  # a hit before the onset is not a detection
    assert detection_delay(early, end_s, 5, 3.5) == pytest.approx(1.5)
    assert detection_delay(verdicts, end_s, 7, 3.5) is None  # never named
    assert detection_delay(verdicts, end_s, NORMAL_CLASS, 3.5) is None  # nothing to detect
    assert detection_delay(verdicts, end_s, 5, None) is None  # onset unknown


def test_isolation_keeps_the_faulty_joint_and_clears_the_coupled_ones():
    # two arms' windows at two times: groups 0 and 1 are one arm, 2 another
    score = np.array([9.0, 2.0, 0.5, 4.0, 3.5, 1.5, 0.2])
    verdict = np.array([3, 3, NORMAL_CLASS, 6, 6, 10, NORMAL_CLASS])
    groups = np.array([0, 0, 0, 1, 1, 2, 2])
    out = isolate(score, verdict, groups)
    assert 2.0 < ISOLATION * 9.0  # joint 2 of time 0 is coupling ...
    assert out.tolist() == [3, NORMAL_CLASS, NORMAL_CLASS, 6, 6, 10, NORMAL_CLASS]  # ... two as abnormal stay
    assert isolate(score[:0], verdict[:0], groups[:0]).size == 0


def test_isolation_trusts_the_network_naming_another_joint():
    score = np.array([3.0, 2.5, 2.0, 2.0])
    verdict = np.array([2, 5, 5, 6])
    network = np.array([2, NORMAL_CLASS, NORMAL_CLASS, NORMAL_CLASS])  # it names a fault on joint 0 of time 0
    groups = np.array([0, 0, 1, 1])
    out = isolate(score, verdict, groups, network)
    assert out.tolist() == [2, NORMAL_CLASS, 5, 6]  # time 1: the network names none, the health check decides


def test_a_flagged_frozen_reading_takes_its_arms_fault():
    """A stuck last joint shakes the links below it: they score higher, yet the frozen joint is the fault."""
    score = np.array([4.0, 3.0, 1.5, 4.0, 3.0, 0.5])
    verdict = np.array([5, 6, 7, 5, 6, NORMAL_CLASS])
    frozen = np.array([False, False, True, False, False, True])  # time 1: frozen but not flagged
    groups = np.array([0, 0, 0, 1, 1, 1])
    out = isolate(score, verdict, groups, frozen=frozen)
    assert out.tolist() == [NORMAL_CLASS, NORMAL_CLASS, 7, 5, 6, NORMAL_CLASS]
    assert isolate(score, verdict, groups).tolist() == [5, 6, NORMAL_CLASS, 5, 6, NORMAL_CLASS]  # the score rule alone


def test_the_joint_the_sensor_signature_locates_keeps_its_reading_fault_and_the_others_lose_theirs():
    """A sensor offset on joint 1 moves the links it carries: the network names sensor faults on joints 2 and
    3 too, louder than its own. The signature names joint 1. Where the arm shows an actuator fault, whose
    disturbance reads as a sensor fault too, the rule stands aside."""
    f6, f7, f3 = ([f.id for f in FAULTS].index(k) for k in ("F6", "F7", "F3"))
    score = np.array([1.2, 4.0, 3.0, 1.2, 4.0, 3.0, 1.2, 4.0, 3.0])
    verdict = np.array([f6, f6, f7, NORMAL_CLASS, f6, f7, f6, f3, f6])
    located = np.array([True, False, False, True, False, False, True, False, False])
    groups = np.repeat([0, 1, 2], 3)
    assert isolate(score, verdict, groups).tolist()[:3] == [NORMAL_CLASS, f6, f7]  # the score rule alone: wrong
    out = isolate(score, verdict, groups, located=located)
    assert out.tolist() == [f6, NORMAL_CLASS, NORMAL_CLASS,  # the located joint's reading fault stands
                            NORMAL_CLASS, f6, f7,  # not flagged there: no rule (it only clears and keeps)
                            NORMAL_CLASS, f3, f6]  # an actuator fault in the arm: the score rule alone
    assert SIGNATURE_CLASSES[[f.id for f in FAULTS].index("F5")] and not SIGNATURE_CLASSES[[f.id for f in FAULTS].index("F8")]


def test_among_joints_all_named_a_readings_fault_the_one_the_signature_points_at_keeps_it_below_its_threshold():
    """Two joints of an arm flagged and named a reading's offset, joint 1 louder: the score rule alone keeps joint 1.
    The signature pointing at joint 0 from POINTED_LEVEL of its threshold on makes joint 0 the fault (its decision
    between flagged faults needs no threshold of its own); below that level the score rule stands."""
    health = HealthModel(Gaussian(np.zeros(2, np.float32), np.eye(2, dtype=np.float32)), 1.0, 1.0, {},
                         signature_threshold=10.0)
    features = np.array([[2, 0], [3, 0]], np.float32)  # scores 2 and 4.5: joint 0 below half of joint 1's
    proba = np.full((2, 10), 0.01, np.float32)
    proba[:, class_index("F6")] = 0.9
    groups = np.zeros(2, int)
    f6 = class_index("F6")
    for level, expect in ((POINTED_LEVEL + 0.05, [f6, NORMAL_CLASS]), (POINTED_LEVEL - 0.05, [NORMAL_CLASS, f6])):
        detectors = {"sensor": np.array([10.0 * level, 1.0])}
        assert verdicts(proba, features, health, None, groups=groups, detectors=detectors)[1].tolist() == expect


def test_a_frozen_reading_is_a_fault_stuck_or_zero_even_where_no_detector_flags_it_or_the_network_reads_another():
    """A reading that stays exactly the same while its reference moves is a fault whatever the detectors score
    (its own score: the reference's motion over FROZEN_MOTION_RAD), named F8 or F9 by the network's ranking of the
    two, and never unknown; below 1 (a reference that hardly moves) it is no fault."""
    health = HealthModel(Gaussian(np.zeros(2, np.float32), np.eye(2, dtype=np.float32)), 1.0, 1.0, {})
    features = np.zeros((3, 2), np.float32)
    proba = np.full((3, N_CLASSES), 0.01, np.float32)
    proba[:, NORMAL_CLASS] = 0.8
    proba[:, class_index("F7")] = 0.15  # the network's first fault: a reading's gain
    proba[:, class_index("F9")] = 0.03
    score, verdict = verdicts(proba, features, health, None, frozen_score=np.array([3.0, 0.5, 0.0]))
    assert score.tolist() == [3.0, 0.5, 0.0] and verdict.tolist() == [class_index("F9"), NORMAL_CLASS, NORMAL_CLASS]
    assert FROZEN_CLASSES.sum() == 2 and FROZEN_CLASSES[class_index("F8")] and FROZEN_CLASSES[class_index("F9")]


def test_a_dead_actuator_is_stuck_or_broken_by_what_its_effort_shows():
    """F3 delivers a torque that is not the one asked, F4 none: the window's effort decides between the two
    names, within its own noise (a dead drive's reading is its noise around 0), whatever the network ranks."""
    rng = np.random.default_rng(2)
    pre = Preprocessor(("position", "effort"), None, Normalizer(np.zeros(2), np.ones(2), 1.0))
    x = np.zeros((4, 2, 216))
    x[1, 1] = 30.0  # the simulator's stuck actuator: exactly 30 N m
    x[2, 1] = 0.5 * rng.standard_normal(216)  # a dead drive read through a noisy sensor
    x[3, 1] = 1.0 + 0.5 * rng.standard_normal(216)  # stuck at 1 N m, as noisy
    assert pre.no_torque(x).tolist() == [True, False, True, False]
    # a dead drive's sensor with an offset, and filtered (its samples not independent): within 1 % of the
    # robot's normal effort spread (here 20 N m) it is no torque still
    smooth = np.convolve(0.5 * rng.standard_normal(226), np.ones(10) / 10, "valid")[:216]
    robot = Preprocessor(("position", "effort"), None, Normalizer(np.zeros(2), np.array([1.0, 20.0]), 1.0))
    dead = np.zeros((2, 2, 216))
    dead[0, 1], dead[1, 1] = 0.15 + 0.5 * rng.standard_normal(216), smooth
    assert robot.no_torque(dead).all() and not robot.no_torque(x[[1, 3]]).any()
    f3, f4, f6 = ([f.id for f in FAULTS].index(k) for k in ("F3", "F4", "F6"))
    health = HealthModel(Gaussian(np.zeros(2, np.float32), np.eye(2, dtype=np.float32)), 1.0, 1.0, {})
    proba = np.full((4, 10), 0.01, np.float32)
    proba[[0, 1], f3] = proba[2, f4] = proba[3, f6] = 0.91
    _, verdict = verdicts(proba, np.full((4, 2), 3.0, np.float32), health, None, no_torque=pre.no_torque(x))
    assert verdict.tolist() == [f4, f3, f4, f6]  # a sensor fault's name is left alone


def test_a_reading_is_frozen_only_while_its_reference_moves():
    pre = Preprocessor(("position", "reference", "effort"), None, Normalizer(np.zeros(3), np.ones(3), 1.0))
    t = np.linspace(0, 1, 50)
    windows = np.zeros((3, 3, 50), np.float32)
    windows[0, 0], windows[0, 1] = 0.3, 0.2 * t  # stuck while the reference moves 0.2 rad
    windows[1, 0] = windows[1, 1] = 0.2 * t  # following it
    windows[2, 0], windows[2, 1] = 0.1, 0.1 + 1e-4 * t  # at rest, the reference's noise only
    tail = 11 / 49  # of the time, the window's last quarter (12 samples)
    scores = pre.frozen_scores(windows)
    np.testing.assert_allclose(scores, [0.2 * tail / 0.01, 0.0, 1e-4 * tail / 0.01], rtol=1e-3)  # in FROZEN_MOTION_RAD
    assert (scores > 1).tolist() == [True, False, False]


@pytest.mark.parametrize("joints", [1, 3])
def test_without_the_detector_the_gain_share_points_only_where_the_signature_explains_the_window(joints):
    """One joint: the share is given where the signature's F ratio is above SPLIT_EXPLAINED (a window across an
    onset is explained less), NOT_POINTED elsewhere; on an arm of several joints (a detector) it is given as is."""
    arm = PlanarArm(ArmParams.uniform(joints, mass=1.3, length=0.3))
    robot = RobotModel.fit([_resampled(arm, seed=s, noise=0.2) for s in range(2)], COMMANDED)
    pre = Preprocessor(COMMANDED, robot, Normalizer(np.zeros(len(COMMANDED)), np.ones(len(COMMANDED)), 1.0))
    x = np.zeros((4, len(pre.window_channels), 8))
    x[:, pre.window_channels.index("sensor_signature"), -1] = [0.5, SPLIT_EXPLAINED, 1.5, 9.0]
    x[:, pre.window_channels.index("sensor_gain_share"), -1] = [0.9, 0.9, 0.2, 0.8]
    expected = [NOT_POINTED, NOT_POINTED, 0.2, 0.8] if joints == 1 else [0.9, 0.9, 0.2, 0.8]
    assert pre.gain_share(x).tolist() == expected
    assert ("sensor" in pre.detectors(x)) == (joints > 1)
