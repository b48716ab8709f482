"""Every Python block of the README runs, as written, against a log and a model this test makes."""

import re
from pathlib import Path

import numpy as np
import pytest

from diagnose import TrainConfig, fit_on_windows, load_windows
from replay import RunSpec, SimulationConfig, get_fault, simulate_folder, simulate_runs, write_run_log

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    """``run.mcap`` (normal, then F6 from 10 s) and ``model.pt``, the names the README uses."""
    d = tmp_path_factory.mktemp("readme")
    runs = simulate_runs(SimulationConfig(duration_s=20.0), [RunSpec(get_fault("F6"), onset_s=10.0, seed=11)])
    write_run_log(d / "run.mcap", runs, 0)
    simulate_folder(d / "train", [get_fault(f) for f in ("F1", "F6", "F10")], 3,
                    SimulationConfig(duration_s=12.0), progress=False)
    ws = load_windows(d / "train", "multi", 216, 58, progress=False)
    res = fit_on_windows(ws, "resnet", "multi", train_cfg=TrainConfig(epochs=1), progress=False)
    res.attach_maps()
    res.diagnoser.save(d / "model.pt")
    return d


def test_the_readme_has_python_blocks():
    assert len(BLOCKS) >= 2


def test_readme_blocks_run_in_order(workdir, monkeypatch):
    """The blocks run one after the other in one session, as a reader would type them."""
    monkeypatch.chdir(workdir)
    scope: dict = {}
    for k, block in enumerate(BLOCKS):
        exec(compile(block, f"README.md python block {k + 1}", "exec"), scope)
    # What the blocks leave behind is what their comments say it is.
    w, log = scope["w"], scope["log"]
    assert w.x.dtype == np.float32 and w.x.ndim == 4 and w.x.shape[0] == len(log.names)
    assert w.labels.shape == w.x.shape[:2]
    assert scope["step"].x.shape[0] == w.x.shape[0] and scope["step"].x.shape[-1] == w.x.shape[-1]
    assert w.x.shape[2] == len(scope["model"].preprocess.window_channels)  # the model's channels, residuals too
    per_joint = scope["result"].summary()["per_joint"]
    assert [r["joint"] for r in per_joint] == log.names and per_joint[0]["truth"] == "F6"


def test_the_readmes_transfer_tables_are_the_benchs_own_output():
    """The tables under "A model for any arm (`jointdiag bench --transfer`)" are docs/bench/transfer.md's, the
    bench's output kept beside the README, each under the same heading: a rerun's numbers go in both or neither."""
    bench = (README.parent / "docs" / "bench" / "transfer.md").read_text()
    tables = re.findall(r"^## (\d+ joint\(s\), target arms .*?)\n\n(\|.*?)\n(?:\n|\Z)", bench, re.S | re.M)
    assert len(tables) >= 6
    readme = README.read_text()
    for title, table in tables:
        assert f"#### {title}\n\n{table}\n" in readme, title
