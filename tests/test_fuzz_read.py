"""Truncated and bit-flipped files: the reader returns data or raises the project's error, nothing else."""

import warnings

import numpy as np
import pytest
from foreign import write_foreign_log
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from replay import JointDiagError, RunSpec, SimulationConfig, simulate_runs, write_run_log
from replay import read_joint_log


@pytest.fixture(scope="module")
def originals(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzz")
    runs = simulate_runs(SimulationConfig(duration_s=4.0), [RunSpec(seed=1)])
    ours = d / "ours.mcap"
    write_run_log(ours, runs, 0)
    t = 10**18 + np.arange(300, dtype=np.int64) * 2_000_000
    foreign = d / "foreign.mcap"
    write_foreign_log(foreign, t, [["b", "a"]] * 300, np.ones((300, 2)), np.zeros((300, 2)), np.zeros((300, 2)),
                      chunk_size=4096)
    return {"ours": ours.read_bytes(), "foreign": foreign.read_bytes()}


def _read_or_project_error(tmp_path, data: bytes):
    path = tmp_path / "case.mcap"
    path.write_bytes(data)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            log = read_joint_log(path)
        except JointDiagError:
            return None
    assert log.position.shape == (len(log), len(log.names))
    return log


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(which=st.sampled_from(["ours", "foreign"]), fraction=st.floats(0, 1))
def test_truncated(originals, tmp_path, which, fraction):
    data = originals[which]
    _read_or_project_error(tmp_path, data[: int(len(data) * fraction)])


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(which=st.sampled_from(["ours", "foreign"]), flips=st.lists(st.tuples(st.floats(0, 1), st.integers(0, 7)),
                                                                   min_size=1, max_size=4))
def test_bit_flipped(originals, tmp_path, which, flips):
    data = bytearray(originals[which])
    for where, bit in flips:
        data[min(len(data) - 1, int(where * len(data)))] ^= 1 << bit
    log = _read_or_project_error(tmp_path, bytes(data))
    if log is not None and which == "ours":
        # Whatever survives is never silently corrupted sample data: CRCs guard the chunks.
        clean = _read_or_project_error(tmp_path, originals[which])
        n = min(len(log), len(clean))
        if log.names == clean.names and np.array_equal(log.time_ns[:n], clean.time_ns[:n]):
            np.testing.assert_array_equal(log.position[:n], clean.position[:n])
