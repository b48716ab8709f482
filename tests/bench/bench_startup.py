"""Benchmark: how long ``jointdiag`` takes to start, against ``python -c "import numpy"``.

Times ``jointdiag --help``, ``jointdiag inspect LOG --help`` and ``jointdiag inspect LOG`` of a
simulated 40 s log as whole processes, each in pairs with the yardstick run back to back
(alternating which goes first), and prints the median wall time and the median of the
per-pair ratios (goal: <= 3). Run: ``python tests/bench/bench_startup.py [--repeats K]``.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

YARDSTICK = [sys.executable, "-c", "import numpy"]
JOINTDIAG = [sys.executable, "-m", "diagnose.cli"]


def wall(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=15, help="timed pairs per command, after a warm-up")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run(JOINTDIAG + ["simulate", "--out", tmp, "--faults", "F6", "--runs-per-fault", "1",
                                    "--duration", "40", "--onset", "20"], check=True, stdout=subprocess.DEVNULL)
        log = str(next(Path(tmp).glob("*.mcap")))
        cases = {"jointdiag --help": ["--help"], "jointdiag inspect LOG --help": ["inspect", log, "--help"],
                 "jointdiag inspect LOG": ["inspect", log]}
        print(f"yardstick: python -c 'import numpy'; LOG: a 40 s, 100 Hz simulated run; {args.repeats} pairs each")
        print(f"{'command':32s} {'median (s)':>10s} {'yardstick (s)':>13s} {'ratio':>6s} {'min-max':>11s}")
        for name, argv in cases.items():
            cmd = JOINTDIAG + argv
            wall(cmd), wall(YARDSTICK)  # warm-up: page cache, .pyc files
            pairs = []
            for k in range(args.repeats):
                if k % 2 == 0:
                    t_cmd, t_yard = wall(cmd), wall(YARDSTICK)
                else:
                    t_yard, t_cmd = wall(YARDSTICK), wall(cmd)
                pairs.append((t_cmd, t_yard))
            ratios = [a / b for a, b in pairs]
            print(f"{name:32s} {statistics.median(a for a, _ in pairs):10.3f} "
                  f"{statistics.median(b for _, b in pairs):13.3f} {statistics.median(ratios):6.2f} "
                  f"{min(ratios):5.2f}-{max(ratios):.2f}")


if __name__ == "__main__":
    main()
