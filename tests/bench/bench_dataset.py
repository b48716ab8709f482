"""Benchmark: windows/s building a data set from 100 runs of 40 s (cold, then from the cache).

Run: ``python tests/bench/bench_dataset.py``.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from replay import FAULTS
from replay import build_windows
from replay import simulate_folder
from replay import SimulationConfig
from replay import MULTI_CHANNELS


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        data, cache = Path(tmp) / "data", Path(tmp) / "cache"
        simulate_folder(data, list(FAULTS), 10, SimulationConfig(), progress=False)
        t0 = time.perf_counter()
        ws = build_windows(data, MULTI_CHANNELS, cache_dir=cache, progress=False)
        cold = time.perf_counter() - t0
        t0 = time.perf_counter()
        build_windows(data, MULTI_CHANNELS, cache_dir=cache, progress=False)
        warm = time.perf_counter() - t0
    n = len(ws)
    print(f"100 runs x 40 s at 100 Hz -> {n:,} windows of {ws.length} samples, stride {ws.stride}, "
          f"{len(MULTI_CHANNELS)} channels")
    print(f"cold (read + resample + window): {cold:6.2f} s  {n / cold:10,.0f} windows/s")
    print(f"from the cache:                  {warm:6.2f} s  {n / warm:10,.0f} windows/s")


if __name__ == "__main__":
    main()
