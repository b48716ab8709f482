"""Start-up: each verb imports what it uses, when it uses it; --help and inspect load no heavy library."""

import argparse
import json
import subprocess
import sys

import pytest

from diagnose.cli import build_parser

HEAVY = {"torch", "rerun", "polars", "sklearn", "openTSNE", "ray", "matplotlib", "scipy", "pyarrow"}
# Runs the CLI as the console script does, then reports every module the run imported (on stderr's last line).
_WRAPPER = """
import json, sys
from diagnose.cli import main
try:
    rc = main(sys.argv[1:])
except SystemExit as stop:
    rc = stop.code
sys.stdout.flush()
print("\\n" + json.dumps({"rc": rc, "modules": sorted(sys.modules)}), file=sys.stderr)
"""


def run_traced(*args) -> tuple[subprocess.CompletedProcess, int, set[str]]:
    """Run ``jointdiag ARGS`` in a fresh interpreter; also return its exit code and the top-level packages it loaded."""
    proc = subprocess.run([sys.executable, "-c", _WRAPPER, *map(str, args)], capture_output=True, text=True)
    report = json.loads(proc.stderr.rstrip().rsplit("\n", 1)[-1])
    return proc, report["rc"], {m.split(".")[0] for m in report["modules"]}


def _verbs() -> list[str]:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sorted(sub.choices)


def test_every_verb_is_checked():
    assert {"simulate", "inspect", "train", "evaluate", "bench", "replay", "batch", "demo"} <= set(_verbs())


@pytest.mark.parametrize("args", [("--help",), ("--version",)] + [(v, "--help") for v in _verbs()],
                         ids=lambda a: " ".join(a))
def test_help_imports_no_heavy_library(args):
    proc, rc, loaded = run_traced(*args)
    assert rc == 0 and proc.stdout.startswith(("usage: jointdiag", "jointdiag ")), proc.stderr
    assert not loaded & HEAVY, f"jointdiag {' '.join(args)} imported {sorted(loaded & HEAVY)}"
    assert "numpy" not in loaded  # the parser needs the fault catalogue only


def test_inspect_and_simulate_import_no_heavy_library(tmp_path):
    proc, rc, loaded = run_traced("simulate", "--out", tmp_path, "--faults", "F3", "--runs-per-fault", 1,
                                  "--duration", 4)
    assert rc == 0 and "wrote 1 log(s)" in proc.stdout
    assert not loaded & HEAVY, sorted(loaded & HEAVY)
    log = next(tmp_path.glob("F3-*.mcap"))
    proc, rc, loaded = run_traced("inspect", log)
    assert rc == 0 and "/joint_states" in proc.stdout and "F3 actuator stuck" in proc.stdout
    assert not loaded & HEAVY, sorted(loaded & HEAVY)
    assert {"numpy", "zstandard"} <= loaded  # what reading a log does need


def test_a_verb_that_needs_torch_loads_it_when_it_runs(tmp_path):
    # evaluate reads the checkpoint with torch: it must arrive lazily and the verb must still run to its
    # one-line error (a full train + evaluate run is in test_cli_train.py).
    proc, rc, loaded = run_traced("evaluate", tmp_path / "none.pt", tmp_path)
    assert rc == 2 and "no such model file" in proc.stderr and "Traceback" not in proc.stderr
    assert "torch" in loaded
