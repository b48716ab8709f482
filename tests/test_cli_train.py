"""`jointdiag train` / `evaluate` / `bench --quick` through the command line."""

import json

import pytest
import torch


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    from conftest import run_cli
    root = tmp_path_factory.mktemp("cli")
    run_cli("simulate", "--out", root / "train", "--faults", "F2,F4,F8,F10", "--runs-per-fault", 4,
            "--duration", 8, "--seed", 1, check_rc=0)
    run_cli("simulate", "--out", root / "test", "--faults", "F2,F4,F8,F10", "--runs-per-fault", 2,
            "--duration", 8, "--seed", 77, check_rc=0)
    return root


def test_train_then_evaluate_on_other_seeds(cli, data, tmp_path):
    model = tmp_path / "m.pt"
    proc = cli("train", data / "train", "--model", "resnet", "--out", model, "--window", 100, "--stride", 25,
               "--epochs", 6, "--seed", 3, check_rc=0)
    assert "trained ResNet (multi input, split by run)" in proc.stdout and str(model) in proc.stdout
    assert torch.load(model, weights_only=True)["format"] == "jointdiag-checkpoint"
    out = json.loads(cli("evaluate", model, data / "test", "--json", check_rc=0).stdout)
    assert 0 <= out["accuracy"] <= 1 and out["windows"] == 8 * 29
    cm = out["confusion"]
    assert len(cm) == 10 and sum(map(sum, cm)) == out["windows"]
    assert [sum(row) for row in cm][1] == out["per_class"]["F2"]["support"] == 2 * 29  # rows = true class
    assert out["accuracy"] > 0.6
    text = cli("evaluate", model, data / "test", check_rc=0).stdout
    assert "confusion (rows: true class" in text and "F4 actuator broken" in text
    bf16 = json.loads(cli("evaluate", model, data / "test", "--precision", "bf16", "--json", check_rc=0).stdout)
    assert (out["precision"], bf16["precision"]) == ("fp32", "bf16") and bf16["windows"] == out["windows"]
    assert abs(bf16["accuracy"] - out["accuracy"]) <= 2 / out["windows"]  # bf16 names the same classes
    proc = cli("evaluate", model, data / "test", "--window", 64)
    assert proc.returncode == 2 and "trained on a window of 100 samples, not 64" in proc.stderr


@pytest.mark.parametrize("case", ["empty", "one-class", "bad-model", "long-window", "corrupt", "missing",
                                  "no-epochs", "out-is-a-folder", "mixed-rates"])
def test_bad_input_one_line_exit_2_no_checkpoint(cli, data, tmp_path, case):
    model = tmp_path / "m.pt"
    if case == "empty":
        (tmp_path / "empty").mkdir()
        proc, msg = cli("train", tmp_path / "empty", "--out", model), "holds no .mcap logs"
    elif case == "one-class":
        cli("simulate", "--out", tmp_path / "one", "--faults", "F3", "--runs-per-fault", 3, "--duration", 4, check_rc=0)
        proc, msg = cli("train", tmp_path / "one", "--out", model), "one class only"
    elif case == "bad-model":
        proc, msg = cli("train", data / "train", "--model", "transformer", "--out", model), "invalid choice"
    elif case == "long-window":
        proc, msg = cli("train", data / "train", "--window", 5000, "--out", model), "fewer than one window of 5000"
    elif case == "no-epochs":  # said before the logs are read (a folder too small to train on said that first)
        (tmp_path / "odd").mkdir()
        (tmp_path / "odd" / "notes.mcap").write_text("not a log")
        proc, msg = cli("train", tmp_path / "odd", "--epochs", 0, "--out", model), "--epochs must be a whole number >= 1"
    elif case == "out-is-a-folder":  # refused before the training, not after it
        (tmp_path / "models").mkdir()
        proc, msg = cli("train", data / "train", "--out", tmp_path / "models"), "models: is a folder; give a file name"
    elif case == "mixed-rates":  # once the first log's rate, the others resampled to it, said nowhere
        cli("simulate", "--out", tmp_path / "slow", "--faults", "F2,F10", "--runs-per-fault", 1, "--duration", 8,
            "--rate", 50, check_rc=0)
        proc, msg = cli("train", data / "train", tmp_path / "slow", "--out", model), "at 50.0 Hz, the first log"
        assert "choose it with --rate HZ" in proc.stderr
    elif case == "corrupt":
        model.write_bytes(b"\x00" * 100)
        proc, msg = cli("evaluate", model, data / "test"), "not a readable jointdiag checkpoint"
    else:
        proc, msg = cli("evaluate", tmp_path / "none.pt", data / "test"), "no such model file"
    assert proc.returncode == 2 and msg in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    if case != "corrupt":
        assert not model.exists() and not list(tmp_path.glob("*.part"))


def test_bench_quick(cli, tmp_path):
    proc = cli("bench", "--quick", "--out", tmp_path / "bench", check_rc=0)
    assert "bench --quick done" in proc.stdout
    md = (tmp_path / "bench" / "bench.md").read_text()
    for needle in ("Table 3", "Table 4", "| ResNet |", "| LSTM |", "| SVM |", "| ANN |", "| CNN |",
                   "split by window", "fused", "SNR", "windows/s"):
        assert needle in md, needle
    for name in ("table3.csv", "table4.csv", "snr.csv", "inference.csv", "curves.png", "snr.png", "bench.json"):
        assert (tmp_path / "bench" / name).stat().st_size > 0
    res = json.loads((tmp_path / "bench" / "bench.json").read_text())
    assert {t["model"] for t in res["trials"]} == {"resnet", "cnn", "lstm", "mlp", "svm"}
    assert all(0 <= t["test_acc"] <= 1 for t in res["trials"])
