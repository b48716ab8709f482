"""Resampling, input channels, sliding windows, labels and normalisation."""

import math

import numpy as np
import pytest
from foreign import write_foreign_log

from replay import RunSpec, SimulationConfig, TooShortError, get_fault, simulate_runs, write_run_log
from replay import read_joint_log
from diagnose.preprocess import Normalizer
from replay import FUSED_A, FUSED_B, MULTI_CHANNELS, input_channels, resample, sliding_windows, window_log


def test_sliding_windows_are_views_with_the_right_values():
    a = np.arange(50.0).reshape(25, 2)
    w = sliding_windows(a, 6, 4)
    assert w.shape == (5, 6, 2) and np.shares_memory(w, a) and not w.flags.writeable
    for k in range(5):
        np.testing.assert_array_equal(w[k], a[4 * k:4 * k + 6])
    assert sliding_windows(a, 26, 1).shape == (0, 26, 2)


def test_resample_500hz_jitter_to_100hz_and_report_gaps(tmp_path):
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.normal(2e-3, 2e-4, 5000))
    t = t[(t < 4.0) | (t > 4.5)]  # a 0.5 s hole
    f = lambda x: np.sin(2 * np.pi * 0.7 * x)  # noqa: E731
    path = tmp_path / "jitter.mcap"
    write_foreign_log(path, (10**18 + t * 1e9).astype(np.int64), [["a"]] * len(t), f(t)[:, None],
                      np.cos(t)[:, None], np.zeros((len(t), 1)), extra_topics=False)
    res = resample(read_joint_log(path), 100.0)
    assert res.rate_hz == 100.0
    np.testing.assert_allclose(np.diff(res.time_ns), 1e7, atol=1)
    assert len(res.gaps) == 1 and res.gaps[0][0] == "a"
    _, a, b = res.gaps[0]
    assert 3.9 < a < 4.05 and 4.45 < b < 4.6
    ts = res.time_s + t[0]
    ok = res.valid[:, 0]
    assert not ok[(ts > 4.05) & (ts < 4.45)].any()
    np.testing.assert_allclose(res.signals["position"][ok, 0], f(ts[ok]), atol=2e-3)


def test_short_nan_holes_are_interpolated_not_gaps(tmp_path):
    t = 10**18 + np.arange(100, dtype=np.int64) * 10_000_000
    pos = np.arange(100.0)[:, None]
    pos[40] = math.nan
    path = tmp_path / "hole.mcap"
    write_foreign_log(path, t, [["a"]] * 100, pos, np.zeros((100, 1)), np.zeros((100, 1)), extra_topics=False)
    res = resample(read_joint_log(path))
    assert res.gaps == [] and res.valid.all()
    assert res.signals["position"][40, 0] == pytest.approx(40.0)


@pytest.fixture(scope="module")
def onset_log(tmp_path_factory):
    runs = simulate_runs(SimulationConfig(duration_s=20.0), [RunSpec(get_fault("F8"), onset_s=10.0, seed=4)])
    path = tmp_path_factory.mktemp("w") / "F8.mcap"
    write_run_log(path, runs, 0)
    return path, runs


def test_channels_and_fused_signal(onset_log):
    path, runs = onset_log
    res = resample(read_joint_log(path))
    x = input_channels(res, ("tracking_error", "actuator_residual", "fused", "effort"))
    np.testing.assert_array_equal(x[:, 0, 0], runs.reference[0, :, 0] - runs.position[0, :, 0])
    np.testing.assert_array_equal(x[:, 0, 1], runs.effort[0, :, 0] - runs.command[0, :, 0])
    np.testing.assert_allclose(x[:, 0, 2], FUSED_A * x[:, 0, 0] + FUSED_B * x[:, 0, 3])


def test_window_labels_and_straddle(onset_log):
    path, runs = onset_log
    w = window_log(resample(read_joint_log(path)), MULTI_CHANNELS, 200, 50)
    assert w.x.shape == (1, 37, len(MULTI_CHANNELS), 200) and w.x.dtype == np.float32
    before, after = w.end_s < 10.0, w.start_s >= 10.0
    assert np.all(w.labels[0, before] == 9) and np.all(w.labels[0, w.end_s >= 10.0] == 7)
    assert not w.straddle[0, before].any() and not w.straddle[0, after].any()
    assert w.straddle[0, ~before & ~after].all() and (~before & ~after).sum() == 3
    effort = MULTI_CHANNELS.index("effort")
    np.testing.assert_array_equal(w.x[0, 5, effort], runs.effort[0, 250:450, 0].astype(np.float32))
    with pytest.raises(TooShortError, match="fewer than one window of 5000"):
        window_log(resample(read_joint_log(path)), MULTI_CHANNELS, 5000, 50, path)


def test_normaliser_uses_normal_training_windows_only():
    rng = np.random.default_rng(0)
    normal = rng.normal(3.0, 2.0, (50, 2, 20)).astype(np.float32)
    faulty = rng.normal(40.0, 9.0, (50, 2, 20)).astype(np.float32)
    train, y = np.concatenate([normal, faulty]), np.array([9] * 50 + [2] * 50)
    test = rng.normal(-9.0, 0.1, (50, 2, 20)).astype(np.float32)
    plain = Normalizer.fit(train, y)
    plain.compress = 0.0
    np.testing.assert_allclose(plain.mean, normal.mean(axis=(0, 2)), rtol=1e-5)  # the normal windows' statistics
    z = plain(normal)
    np.testing.assert_allclose(z.mean(axis=(0, 2)), 0, atol=1e-5)
    np.testing.assert_allclose(z.std(axis=(0, 2)), 1, atol=1e-4)
    assert plain(test).mean() < -3  # the test set's own statistics were never used
    squashed = Normalizer.fit(train, y)  # default: k asinh(z / k) with k = 1
    np.testing.assert_allclose(squashed(faulty), np.arcsinh(plain(faulty)), rtol=1e-5)
    again = Normalizer.from_dict(squashed.to_dict())
    np.testing.assert_array_equal(again(test), squashed(test))
    assert Normalizer.fit(faulty).mean[0] == pytest.approx(faulty[:, 0].mean(), rel=1e-5)  # no labels: all windows
