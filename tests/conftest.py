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
