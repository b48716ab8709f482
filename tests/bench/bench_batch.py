"""Benchmark: `jointdiag batch` over 1,000 simulated runs of 40 s with 1 and with 2 workers.

Reports logs/s, windows/s, the speed-up from 1 to 2 workers, and the peak memory of the
batch process and its workers at 250 and at 1,000 logs (it must not grow with the count).
Needs a model: ``jointdiag demo`` leaves one in recordings/demo/resnet.pt.
Run: ``python tests/bench/bench_batch.py [--model PATH] [--runs 1000] [--data DIR]``.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import polars as pl

from replay import FAULTS
from replay import simulate_folder
from replay import SimulationConfig


def batch(inputs: list[str], model: str, out: Path, workers: int) -> tuple[float, float]:
    """Wall seconds and peak RSS (MB) of the largest process of one batch run."""
    shutil.rmtree(out, ignore_errors=True)
    # A fresh wrapper process per run, so its children's peak RSS is this batch's alone.
    wrapper = ("import resource, subprocess, sys; subprocess.run(sys.argv[1:], check=True, "
               "stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL); "
               "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", wrapper, sys.executable, "-m", "diagnose.cli", "batch", *inputs,
                           "--model", model, "--out", str(out), "--workers", str(workers)],
                          check=True, capture_output=True, text=True)
    return time.perf_counter() - t0, int(proc.stdout.strip()) / 1024


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", default="recordings/demo/resnet.pt")
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--data", default=None, help="keep the simulated logs here (default: a temporary folder)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(args.data or Path(tmp) / "logs")
        if len(list(data.glob("*.mcap"))) < args.runs:
            t0 = time.perf_counter()
            simulate_folder(data, list(FAULTS), args.runs // 10, SimulationConfig(), seed=9, progress=False)
            print(f"simulated {args.runs} runs of 40 s in {time.perf_counter() - t0:.0f} s")
        logs = sorted(str(p) for p in data.glob("*.mcap"))[: args.runs]
        quarter = logs[: len(logs) // 4]
        out = Path(tmp) / "out"
        _, rss_quarter = batch(quarter, args.model, out, 1)
        t1, rss1 = batch(logs, args.model, out, 1)
        windows = pl.read_parquet(out / "windows.parquet").height
        t2, rss2 = batch(logs, args.model, out, 2)
    n = len(logs)
    print(f"{n} logs, {windows:,} windows")
    print(f"1 worker : {t1:6.1f} s  {n / t1:6.2f} logs/s  {windows / t1:8,.0f} windows/s")
    print(f"2 workers: {t2:6.1f} s  {n / t2:6.2f} logs/s  {windows / t2:8,.0f} windows/s  speed-up {t1 / t2:.2f}x")
    print(f"peak memory, 1 worker (the batch process itself): {rss_quarter:.0f} MB at {len(quarter)} logs, "
          f"{rss1:.0f} MB at {n} logs; 2 workers, largest process: {rss2:.0f} MB")


if __name__ == "__main__":
    main()
