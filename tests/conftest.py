import atexit
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

os.environ.setdefault("RERUN_ANALYTICS", "0")  # keep the rerun CLI from printing its first-run banner
# The window cache of CLI runs under test goes to a throw-away folder, not the user's ~/.cache.
os.environ["JOINTDIAG_CACHE"] = tempfile.mkdtemp(prefix="jointdiag-test-cache-")
atexit.register(shutil.rmtree, os.environ["JOINTDIAG_CACHE"], ignore_errors=True)  # not left behind in /tmp
VENV_BIN = Path(sys.executable).parent


def pytest_configure(config):
    """pytest -n N runs N workers at once, each training and running models in process and in the CLI runs it
    starts: each gets its share of the cores, set here before the workers start (they inherit it). Torch's OpenMP
    threads spin waiting for a descheduled peer where they outnumber the cores: two 2-thread trainings at once on
    2 cores took 6x as long as two 1-thread ones (tests/bench/bench_threads.py)."""
    workers = getattr(config.option, "numprocesses", None)
    if isinstance(workers, int) and workers > 1:
        os.environ.setdefault("OMP_NUM_THREADS", str(max(1, len(os.sched_getaffinity(0)) // workers)))


def run_cli(*args, check_rc: int | None = None, cwd=None) -> subprocess.CompletedProcess:
    """Run ``jointdiag`` as a user would, in a subprocess."""
    proc = subprocess.run([sys.executable, "-m", "diagnose.cli", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd)
    if check_rc is not None:
        assert proc.returncode == check_rc, proc.stderr + proc.stdout
    return proc


@pytest.fixture
def cli():
    return run_cli


@pytest.fixture(scope="session")
def rerun_bin() -> str:
    return str(VENV_BIN / "rerun")
