"""Issue 10's false-alarm target: 50 normal runs of 120 s of held-out arms, calibrated on 10 normal runs of 40 s.

    python tests/bench/bench_false_alarms.py MODEL-J1.pt [MODEL-J3.pt ...] [--runs 50] [--work DIR]
        [--false-alarms-per-hour F]

MODEL-Jn.pt: a model of n-joint randomised arms (e.g. ``model-jN.pt`` of ``jointdiag bench --transfer``).
For each model one arm is drawn inside the ranges from a seed no test or bench uses; the runs go
through ``jointdiag batch``. Prints the runs with a fault verdict and the window false-alarm rate.
``--false-alarms-per-hour`` is calibrate's (its default unless given): the runs hold 100 minutes of each
joint, so at 0.1 a joint an hour a 6-joint arm expects one false window among them.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import polars as pl

from replay import NORMAL, SimulationConfig, draw_arms, simulate_folder

SEED = 70_000


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("models", nargs="+", type=Path)
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--work", type=Path, default=None)
    ap.add_argument("--false-alarms-per-hour", type=str, default=None, metavar="F")
    args = ap.parse_args()
    root = args.work or Path(tempfile.mkdtemp(prefix="bench-false-alarms-"))
    for model in args.models:
        named = re.match(r"model-j(\d+)", model.stem)  # model-jN[-digest].pt, as bench --transfer names them
        if not named:
            sys.exit(f"{model}: the name does not say the joints (model-jN...pt, as bench --transfer writes)")
        joints = int(named.group(1))
        arm = draw_arms(1, joints, SEED + joints)[0]
        tag = f"j{joints}-{arm.arm_id}"
        calib, normal = root / f"calib-{tag}", root / f"normal-{tag}"
        if not calib.exists():
            simulate_folder(calib, [NORMAL], 10, SimulationConfig(duration_s=40.0, joints=joints), seed=SEED + 1,
                            arms=[arm], progress=False)
        if not normal.exists():
            simulate_folder(normal, [NORMAL], args.runs, SimulationConfig(duration_s=120.0, joints=joints),
                            seed=SEED + 2, arms=[arm], progress=False)
        rate = [] if args.false_alarms_per_hour is None else ["--false-alarms-per-hour", args.false_alarms_per_hour]
        suffix = "" if not rate else f"-fa{args.false_alarms_per_hour}"
        cal, out = root / f"cal-{tag}{suffix}.pt", root / f"report-{tag}{suffix}"
        jd = [sys.executable, "-m", "diagnose.cli"]
        subprocess.run([*jd, "calibrate", str(model), str(calib), "--out", str(cal), *rate], check=True,
                       stdout=subprocess.DEVNULL)
        subprocess.run([*jd, "batch", str(normal), "--model", str(cal), "--out", str(out)], check=True,
                       stdout=subprocess.DEVNULL)
        runs = pl.read_parquet(out / "runs.parquet")
        windows = pl.read_parquet(out / "windows.parquet")
        faulty = runs.filter(pl.col("verdict") != NORMAL.id).height
        false = windows.filter(pl.col("verdict") != NORMAL.id).height
        print(f"{tag}: {faulty} of {runs.height} normal runs of 120 s with a fault verdict; "
              f"{false} of {windows.height} windows ({100 * false / windows.height:.3f} %) called a fault")


if __name__ == "__main__":
    main()
