"""Data sets from folders of logs: leak-free split by run, the paper's split, the cache."""

import time
from pathlib import Path

import numpy as np
import pytest

import replay.dataset as dataset_module
from replay import FAULTS
from replay import build_windows, find_logs, split_by_run, split_by_window
from replay import simulate_folder
from replay import SimulationConfig
from replay import stream_windows
from replay import MULTI_CHANNELS


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("data")
    simulate_folder(out, list(FAULTS), 5, SimulationConfig(duration_s=8.0), seed=1, progress=False)
    return out


def test_windows_from_a_folder(folder, tmp_path):
    ws = build_windows(folder, MULTI_CHANNELS, length=100, stride=50, cache_dir=tmp_path)
    assert len(ws.files) == 50 and ws.x.shape[1:] == (len(MULTI_CHANNELS), 100)
    assert np.all(ws.class_counts() == 15 * 5)  # (800 - 100) // 50 + 1 windows a run
    assert sorted(set(ws.run_class.tolist())) == list(range(10))
    np.testing.assert_array_equal(ws.y, ws.run_class[ws.run])  # whole-run faults: every window is the run's class


def test_split_by_run_is_leak_free_and_stratified(folder, tmp_path):
    ws = build_windows(folder, MULTI_CHANNELS, length=100, stride=20, cache_dir=tmp_path)
    train, val, test = split_by_run(ws, seed=3)
    sides = [set(ws.run[i].tolist()) for i in (train, val, test)]
    assert not (sides[0] & sides[1]) and not (sides[0] & sides[2]) and not (sides[1] & sides[2])
    assert len(train) + len(val) + len(test) == len(ws)
    for idx in (train, val, test):
        assert set(ws.y[idx].tolist()) == set(range(10))  # every class on every side
    again = split_by_run(ws, seed=3)
    assert all(np.array_equal(a, b) for a, b in zip((train, val, test), again))
    assert not np.array_equal(split_by_run(ws, seed=4)[0], train)


def test_window_split_mixes_runs(folder, tmp_path):
    ws = build_windows(folder, MULTI_CHANNELS, length=100, stride=20, cache_dir=tmp_path)
    train, val, test = split_by_window(ws, seed=0)
    assert len(train) + len(val) + len(test) == len(ws)
    assert set(ws.run[train].tolist()) & set(ws.run[test].tolist())  # the leak the paper's split has
    assert abs(len(train) / len(ws) - 0.7) < 0.02


def test_second_build_comes_from_the_cache(folder, tmp_path, monkeypatch):
    first = build_windows(folder, MULTI_CHANNELS, length=100, stride=50, cache_dir=tmp_path)
    assert len(list(tmp_path.glob("windows-*.npz"))) == 1
    calls = []
    real = dataset_module.read_arm_logs
    monkeypatch.setattr(dataset_module, "read_arm_logs", lambda *a, **k: calls.append(a) or real(*a, **k))
    second = build_windows(folder, MULTI_CHANNELS, length=100, stride=50, cache_dir=tmp_path)
    assert calls == []  # nothing decoded again
    np.testing.assert_array_equal(first.x, second.x)
    build_windows(folder, MULTI_CHANNELS, length=100, stride=25, cache_dir=tmp_path)  # other parameters
    assert len(calls) == 50 and len(list(tmp_path.glob("windows-*.npz"))) == 2


def test_find_logs_accepts_files_folders_and_globs(folder, tmp_path, monkeypatch):
    assert len(find_logs(folder)) == 50
    assert len(find_logs([str(folder / "F3-*.mcap")])) == 5
    # a folder's .mcap files and rosbag2 folders, nothing else; named twice, listed once; in path order
    (tmp_path / "b.mcap").write_bytes(b"")
    (tmp_path / "x.mcap").mkdir()  # a folder, not a log
    (tmp_path / "a-bag").mkdir()
    (tmp_path / "a-bag" / "metadata.yaml").write_text("rosbag2_bagfile_information: {}")
    (tmp_path / "notes.txt").write_text("")
    found = find_logs([tmp_path, tmp_path / "b.mcap"])
    assert found == [tmp_path / "a-bag", tmp_path / "b.mcap"]
    monkeypatch.chdir(tmp_path)
    assert find_logs(["*.mcap", "a-*"]) == [Path("a-bag"), Path("b.mcap")]  # relative globs stay relative


def test_stream_yields_windows_in_time_order_when_complete(folder):
    path = sorted(folder.glob("F1-*.mcap"))[0]
    steps = list(stream_windows(path, MULTI_CHANNELS, 100, 50))
    assert [s.index for s in steps] == list(range(15))
    assert all(b.end_s > a.end_s for a, b in zip(steps, steps[1:]))
    assert steps[0].end_s == pytest.approx(0.99) and steps[0].x.shape == (1, len(MULTI_CHANNELS), 100)
    ranged = list(stream_windows(path, MULTI_CHANNELS, 100, 50, start_s=3.0, end_s=5.0))
    assert ranged and all(3.0 <= s.end_s <= 5.0 for s in ranged)


def test_stream_paces_at_k_times_real_time(folder):
    path = sorted(folder.glob("F1-*.mcap"))[0]
    t0 = time.perf_counter()
    steps = []
    for s in stream_windows(path, MULTI_CHANNELS, 100, 50, speed=20.0, end_s=4.0):
        assert time.perf_counter() >= s.arrived  # never before its last sample is due
        steps.append(s)
    span = (steps[-1].end_s - steps[0].end_s) / 20.0
    assert time.perf_counter() - t0 >= span


def test_split_by_run_keeps_a_normal_run_of_every_arm_for_training(tmp_path):
    """Each arm's normal behaviour is fitted on its normal training runs: with one normal run an arm,
    the split must not deal any of them out to validation or test."""
    from diagnose import load_windows
    from replay import NORMAL, draw_arms

    arms = draw_arms(6, 1, seed=5)
    simulate_folder(tmp_path / "logs", [NORMAL, FAULTS[0]], 6, SimulationConfig(duration_s=5.0), seed=2, arms=arms,
                    progress=False)
    ws = load_windows(tmp_path / "logs", "multi", window=100, stride=50, progress=False).windows(lambda run: None)
    assert len(ws.arms) == 6
    normal_runs = np.flatnonzero(ws.run_class == 9)
    for seed in range(10):
        train, val, test = split_by_run(ws, seed=seed)
        train_runs = set(ws.run[train].tolist())
        assert {int(ws.run_arm[r]) for r in normal_runs if r in train_runs} == set(range(6))
        assert len(val) and len(test)  # the other runs are still dealt out
