"""Unit tests of the pieces behind the numbers: t-SNE placement, the torque model, the detection delay."""

import numpy as np
import pytest

from diagnose.diagnosis import detection_delay
from diagnose.embeddings import _affinities, place
from diagnose.preprocess import TorqueModel
from replay import MULTI_CHANNELS, NORMAL_CLASS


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


def _windows(weights, n=60, length=216, rate=100.0, seed=0):
    """Raw multi-channel windows whose command is exactly the torque model with ``weights``."""
    rng = np.random.default_rng(seed)
    t = np.arange(length) / rate
    x = np.zeros((n, len(MULTI_CHANNELS), length), np.float32)
    c = {name: i for i, name in enumerate(MULTI_CHANNELS)}
    for k in range(n):
        a, f, ph = rng.uniform(0.2, 1.0), rng.uniform(0.1, 0.5), rng.uniform(0, 6.3)
        r = a * np.sin(2 * np.pi * f * t + ph)
        rd = a * 2 * np.pi * f * np.cos(2 * np.pi * f * t + ph)
        rdd = np.gradient(rd, 1 / rate)
        feats = np.stack([np.cos(r), np.sin(r), rdd, rd, np.tanh(rd / 0.01), np.ones_like(r)], -1)
        x[k, c["reference"]], x[k, c["reference_velocity"]] = r, rd
        x[k, c["command"]] = x[k, c["effort"]] = feats @ weights
    return x


def test_torque_model_recovers_the_arm_from_normal_windows_only():
    weights = np.array([3.9, 0.2, 0.11, 0.05, 0.1, 0.0])  # gravity, inertia, viscous, Coulomb
    x = _windows(weights)
    faulty = x.copy()
    faulty[:, MULTI_CHANNELS.index("command")] += 25.0  # windows of another class must not move the fit
    y = np.r_[np.full(len(x), NORMAL_CLASS), np.zeros(len(x), int)]
    model = TorqueModel.fit(np.concatenate([x, faulty]), y, MULTI_CHANNELS, 100.0)
    np.testing.assert_allclose(model.weights, weights, atol=2e-3)
    res = model.residuals(x, MULTI_CHANNELS)
    assert res.shape == (len(x), 2, x.shape[-1]) and np.abs(res[..., 2:-2]).max() < 0.01
    shifted = x.copy()
    shifted[:, MULTI_CHANNELS.index("effort")] += 5.0  # an actuator offset shows in the effort residual only
    res = model.residuals(shifted, MULTI_CHANNELS)
    assert np.abs(res[:, 0, 2:-2]).max() < 0.01 and np.allclose(res[:, 1, 2:-2], 5.0, atol=0.01)
    again = TorqueModel.from_dict(model.to_dict())
    np.testing.assert_array_equal(again.weights, model.weights)


def test_detection_delay_counts_from_the_onset_to_the_first_right_verdict():
    end_s = np.arange(10, dtype=float)  # windows ending at 0, 1, ..., 9 s
    verdicts = np.array([9, 9, 9, 9, 2, 5, 5, 5, 5, 5])  # wrong class at 4 s, the right one from 5 s
    assert detection_delay(verdicts, end_s, 5, 3.5) == pytest.approx(1.5)
    early = np.array([5, 9, 9, 9, 9, 5, 5, 5, 5, 5])  # a hit before the onset is not a detection
    assert detection_delay(early, end_s, 5, 3.5) == pytest.approx(1.5)
    assert detection_delay(verdicts, end_s, 7, 3.5) is None  # never named
    assert detection_delay(verdicts, end_s, NORMAL_CLASS, 3.5) is None  # nothing to detect
    assert detection_delay(verdicts, end_s, 5, None) is None  # onset unknown
