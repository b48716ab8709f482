"""Benchmark: `jointdiag replay` of a 40 s, 100 Hz run to an .rrd, as fast as possible and live.

Needs a model with t-SNE maps: ``jointdiag demo`` leaves one in recordings/demo/resnet.pt.
Run: ``python tests/bench/bench_replay.py [--model PATH]``.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from diagnose import Diagnoser
from diagnose import replay_to_rerun
from replay import get_fault
from replay import simulate_folder
from replay import SimulationConfig


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", default="recordings/demo/resnet.pt")
    ap.add_argument("--live-seconds", type=float, default=40.0, help="how much of the run to replay at --speed 1")
    args = ap.parse_args()
    if not Path(args.model).exists():
        sys.exit(f"{args.model}: no model; run 'jointdiag demo' first or pass --model")
    diag = Diagnoser.load(args.model)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        log = simulate_folder(tmp / "run", [get_fault("F2")], 1, SimulationConfig(), onset_s=20.0, seed=4242,
                              progress=False).files[0]
        replay_to_rerun(log, diag, save=tmp / "warm.rrd")  # first call pays one-off costs (rerun, torch)
        times = []
        for k in range(3):
            t0 = time.perf_counter()
            (result,), _, _ = replay_to_rerun(log, diag, save=tmp / f"max{k}.rrd")
            times.append(time.perf_counter() - t0)
        t_max = min(times)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "diagnose.cli", "replay", str(log), "--model", args.model,
                        "--save", str(tmp / "cli.rrd")], check=True, stdout=subprocess.DEVNULL)
        t_cli = time.perf_counter() - t0
        (live,), _, _ = replay_to_rerun(log, diag, save=tmp / "live.rrd", speed=1.0, end_s=args.live_seconds)
    lat = live.latency_s * 1e3
    print(f"run: 40 s at 100 Hz, {len(result.end_s)} windows of {diag.window} every {diag.stride} samples, "
          f"model {diag.kind} with {len(diag.tsne)} t-SNE maps")
    print(f"--speed max: {t_max:.3f} s in-process (best of 3) = {40.0 / t_max:.0f}x real time; "
          f"whole CLI incl. Python start-up and imports {t_cli:.2f} s = {40.0 / t_cli:.0f}x")
    print(f"--speed 1: delay from a window's last sample to its verdict sent: median {np.median(lat):.1f} ms, "
          f"p95 {np.percentile(lat, 95):.1f} ms, max {lat.max():.1f} ms over {len(lat)} windows (goal < 50 ms)")


if __name__ == "__main__":
    main()
