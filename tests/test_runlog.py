"""Run logs read back with the mcap library's reader (ros2 decoder) and with `rerun mcap info`."""

import math
import subprocess

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from replay import (COMMAND_TOPIC, GROUND_TRUTH_TOPIC, JOINT_STATES_TOPIC, RUN_METADATA, RunSpec,
                    SimulationConfig, config_from_metadata, get_fault, simulate_runs, write_run_log)


def _read(path):
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()], validate_crcs=True)
        msgs = {}
        for _schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            msgs.setdefault(channel.topic, []).append((message.log_time, decoded))
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        summary = reader.get_summary()
    return msgs, meta, summary


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    config = SimulationConfig(duration_s=12.0, joints=2)
    runs = simulate_runs(config, [RunSpec(get_fault("F7"), fault_joint=1, onset_s=4.0, seed=11, index=3)])
    path = tmp_path_factory.mktemp("log") / "F7-sensor-gain-0003.mcap"
    write_run_log(path, runs, 0)
    return path, runs


def test_values_and_times_round_trip_exactly(logged):
    path, runs = logged
    msgs, _meta, summary = _read(path)
    js, cmd = msgs[JOINT_STATES_TOPIC], msgs[COMMAND_TOPIC]
    assert len(js) == len(cmd) == 1200
    t = np.array([lt for lt, _ in js])
    np.testing.assert_array_equal(np.diff(t), 10_000_000)  # 100 Hz
    assert js[0][1].name == ["joint_1", "joint_2"]
    assert js[5][1].header.stamp.sec * 10**9 + js[5][1].header.stamp.nanosec == t[5]
    for name, topic, field in (("position", js, "position"), ("velocity", js, "velocity"),
                               ("effort", js, "effort"), ("reference", cmd, "position"),
                               ("reference_velocity", cmd, "velocity"), ("command", cmd, "effort")):
        got = np.array([getattr(m, field) for _, m in topic])
        np.testing.assert_array_equal(got, getattr(runs, name)[0], err_msg=name)
    assert summary.statistics.message_count == 2 * 1200 + 2
    assert all(ci.compression == "zstd" for ci in summary.chunk_indexes)
    assert summary.schemas and len(summary.channels) == 3


def test_ground_truth_topic_and_metadata(logged):
    path, _runs = logged
    msgs, meta, _ = _read(path)
    gt = msgs[GROUND_TRUTH_TOPIC]
    assert [lt - gt[0][0] for lt, _ in gt] == [0, 4_000_000_000]
    before, after = gt[0][1].status, gt[1][1].status
    assert [s.message for s in before] == ["F10 normal", "F10 normal"]
    assert [s.name for s in after] == ["joint_1", "joint_2"]
    assert [s.message for s in after] == ["F10 normal", "F7 sensor gain"] and after[1].level == 2
    run = meta[RUN_METADATA]
    for key in ("fault_id", "fault_joint", "onset_s", "snr_db", "rate_hz", "duration_s", "seed", "version"):
        assert key in run
    assert (run["fault_id"], run["fault_joint"], float(run["onset_s"])) == ("F7", "joint_2", 4.0)


def test_metadata_alone_regenerates_the_log(logged, tmp_path):
    path, _runs = logged
    _msgs, meta, _ = _read(path)
    config, spec = config_from_metadata(meta[RUN_METADATA])
    again = tmp_path / path.name
    write_run_log(again, simulate_runs(config, [spec]), 0)
    assert again.read_bytes() == path.read_bytes()


def test_rerun_reads_the_log(logged, rerun_bin):
    path, _ = logged
    proc = subprocess.run([rerun_bin, "mcap", "info", str(path)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    for topic in (JOINT_STATES_TOPIC, COMMAND_TOPIC, GROUND_TRUTH_TOPIC):
        assert topic in proc.stdout
    assert "ros2" in proc.stdout and "Messages                 2402" in proc.stdout


def test_clean_log_of_every_fault_reads_back(tmp_path):
    config = SimulationConfig(duration_s=2.0, snr_db=math.inf)
    from replay import FAULTS
    runs = simulate_runs(config, [RunSpec(f, seed=i, index=i) for i, f in enumerate(FAULTS)])
    for b, spec in enumerate(runs.specs):
        path = tmp_path / f"{spec.run_id}.mcap"
        write_run_log(path, runs, b)
        msgs, meta, _ = _read(path)
        eff = np.array([m.effort for _, m in msgs[JOINT_STATES_TOPIC]])
        np.testing.assert_array_equal(eff, runs.effort[b])
        assert meta[RUN_METADATA]["fault_id"] == spec.fault.id
