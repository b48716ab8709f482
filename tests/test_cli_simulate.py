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
    assert "wrote 20 logs" in proc.stdout and proc.stdout.count("\n") == 1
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
    (["--duration", "0"], "duration s must be a positive number"),
    (["--duration", "-3"], "duration s must be a positive number"),
    (["--rate", "0"], "rate hz must be a positive number"),
    (["--rate", "5000"], "above the integration rate"),
    (["--snr-db", "loud"], "SNR must be a number in dB"),
    (["--fault-joint", "3"], "the arm has 1 joint"),
])
def test_bad_input_one_line_exit_2_nothing_written(cli, tmp_path, args, message):
    out = tmp_path / "out"
    proc = cli("simulate", "--out", out, "--duration", 1, *args)
    assert proc.returncode == 2
    assert message in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert not list(tmp_path.rglob("*.mcap")) and not list(tmp_path.rglob("*.part"))


def test_output_path_that_is_a_file_or_cannot_be_written(cli, tmp_path):
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    for out, message in ((blocker, "is a file, not a folder"), (blocker / "sub", "cannot write here")):
        proc = cli("simulate", "--out", out, "--duration", 1)
        assert proc.returncode == 2 and message in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
