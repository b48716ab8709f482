"""Torch threads against the cores: one training alone and two at once (as ``pytest -n 2`` runs them).

    python tests/bench/bench_threads.py [--threads 1,2] [--windows 2000] [--epochs 2] [--rounds 2]

Each case is a fresh process that trains the default ResNet on random windows (``train_network``,
``--threads`` torch threads); "pair" starts two at once and takes the slower. Prints the wall time of
each case (best of the rounds). On 2 cores, two 2-thread trainings at once are 4 threads on 2 cores:
OpenMP's threads spin waiting for a descheduled peer, which the 1-thread pair does not. Run it on an
idle machine.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time

TRAIN = """
import sys, numpy as np, torch
from diagnose.models import ArchConfig, build_network
from diagnose.train import TrainConfig, train_network
threads, windows, epochs = map(int, sys.argv[1:4])
rng = np.random.default_rng(0)
x = rng.standard_normal((windows, 12, 216)).astype(np.float32)
y = rng.integers(0, 10, windows)
net = build_network(ArchConfig())
def proba(xx):
    with torch.no_grad():
        return torch.softmax(net(torch.from_numpy(xx)), 1).numpy()
train_network(net, x, y, x[:200], y[:200], TrainConfig(epochs=epochs, threads=threads), proba, progress=False)
"""


def _case(threads: int, copies: int, windows: int, epochs: int) -> float:
    """Wall time (s) until the last of ``copies`` trainings started at once ends (their imports included)."""
    args = [sys.executable, "-c", TRAIN, str(threads), str(windows), str(epochs)]
    t0 = time.perf_counter()
    procs = [subprocess.Popen(args) for _ in range(copies)]
    if any(p.wait() for p in procs):
        sys.exit("bench_threads: a training failed")
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", default="1,2", help="thread counts to compare (default: 1,2)")
    ap.add_argument("--windows", type=int, default=2000)
    ap.add_argument("--epochs", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=2)
    a = ap.parse_args()
    counts = [int(k) for k in a.threads.split(",")]
    for copies, name in ((1, "alone"), (2, "pair")):
        for k in counts:
            best = min(_case(k, copies, a.windows, a.epochs) for _ in range(a.rounds))
            print(f"{name:5} {k} thread(s): {best:6.1f} s", flush=True)


if __name__ == "__main__":
    main()
