"""The README's "Your robot" numbers: a teleop-style robot (follower + leader as reference, no command).

Calibrated on 3 normal logs of 2 minutes of the fixture robot (tests/robots.py), then
- false alarms: fault windows in 10 held-out normal logs of 60 s;
- reading faults: a position frozen, zeroed or offset by 0.05 rad on one joint from a drawn onset
  (30 runs): flagged on that joint only, with no fault window before the onset on any joint, and how
  long after the onset the first fault window ends (``READ_AHEAD_S``: a window ending just before the
  onset may already read a faulty sample);
- speed: reading a 10-minute 7-joint 50 Hz log and diagnosing its 6 arm joints (in process).

    python tests/bench/bench_your_robot.py [--model M.pt] [--work DIR]

Without --model it first simulates and trains as the README's step 2 does (15 epochs).
The logs, joints and onsets are drawn from seeds no test uses.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import polars as pl

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from robots import ARM_JOINTS, Fault, write_teleop_log  # noqa: E402

JD = [sys.executable, "-m", "diagnose.cli"]
LEFT, LEAD = "/robot/arm_left_follow/joint_states", "/robot/arm_left_lead/joint_states"
MAP = ["--joint-topic", LEFT, "--reference-topic", LEAD, "--joint-names", ",".join(ARM_JOINTS)]
SIGNALS = "position,velocity,effort,reference"
# A window's last grid point is interpolated between the raw samples around it, so a window ending up to one
# sample period (50 Hz, plus twice the +-6 ms jitter) before the onset already reads a faulty sample.
READ_AHEAD_S = 1 / 50 + 2 * 0.006


def run(*args) -> None:
    subprocess.run([*JD, *map(str, args)], check=True, stdout=subprocess.DEVNULL)


def write_logs(root: Path, seed: int) -> list[tuple[Path, Fault]]:
    rng = np.random.default_rng(2026 + seed)
    base = 900 + 100 * seed
    for k in range(3):
        write_teleop_log(root / "calib" / f"cal{k}.mcap", duration_s=120.0, sides=("left",), cameras=(), seed=base + k)
    for k in range(10):
        write_teleop_log(root / "normal" / f"n{k}.mcap", duration_s=60.0, sides=("left",), cameras=(),
                         seed=base + 10 + k)
    faulty = []
    for k in range(30):
        fault = Fault(("frozen", "zeroed", "offset")[k % 3], ARM_JOINTS[rng.integers(6)], float(rng.uniform(20, 40)),
                      0.05)
        path = root / "faulty" / f"f{k:02d}.mcap"
        write_teleop_log(path, duration_s=60.0, sides=("left",), cameras=(), seed=base + 50 + k, fault=("left", fault))
        faulty.append((path, fault))
    return faulty


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", type=Path, help="a model trained with --signals " + SIGNALS + " at 50 Hz")
    ap.add_argument("--seed", type=int, default=0, help="draws another set of logs (default: 0)")
    ap.add_argument("--work", type=Path, default=None, help="folder for the logs and reports (default: a temp dir)")
    args = ap.parse_args()
    root = args.work or Path(tempfile.mkdtemp(prefix="bench-your-robot-"))
    model = args.model
    if model is None:
        run("simulate", "--out", root / "sim", "--randomize", "--rate", 50, "--runs-per-fault", 8, "--seed", 11)
        model = root / "teleop.pt"
        run("train", root / "sim", "--signals", SIGNALS, "--epochs", 15, "--out", model)
    faulty = write_logs(root, args.seed)
    cal = root / "robot.pt"
    run("calibrate", model, root / "calib", "--out", cal, *MAP)
    for name in ("normal", "faulty"):
        run("batch", root / name, "--model", cal, "--out", root / f"report-{name}", *MAP)
    normal = pl.read_parquet(root / "report-normal" / "windows.parquet")
    judged = normal.filter(pl.col("verdict").is_not_null())  # the others touch a hole in the log
    alarms = judged.filter(pl.col("verdict") != "F10").height
    runs = pl.read_parquet(root / "report-normal" / "runs.parquet")
    flagged = runs.filter(pl.col("verdict") != "F10")
    print(f"normal: {flagged.height} of {runs.height} logs with a fault verdict {flagged['verdict'].to_list()}; "
          f"{alarms} fault windows of {judged.height} with a verdict ({normal.height - judged.height} touch a hole)")
    windows = pl.read_parquet(root / "report-faulty" / "windows.parquet")
    right, delays = 0, []
    for path, fault in faulty:
        mine = windows.filter((pl.col("file") == str(path)) & (pl.col("verdict") != "F10")).sort("end_s")
        early = mine.filter(pl.col("end_s") < fault.onset_s - READ_AHEAD_S).height
        after = mine.filter(pl.col("end_s") >= fault.onset_s - READ_AHEAD_S)
        delay = after["end_s"][0] - fault.onset_s if after.height else float("inf")
        only = set(after["joint"]) == {fault.joint}
        right += only and not early and delay <= 1.0
        delays.append(delay)
        print(f"  {fault.kind:6} {fault.joint:12} onset {fault.onset_s:5.1f} s: first fault window +{delay:.2f} s, "
              f"joints {sorted(set(after['joint']))}, {early} before the onset")
    print(f"faulty: {right} of {len(faulty)} flagged on their joint only within 1 s; delay median "
          f"{statistics.median(delays):.2f} s, max {max(delays):.2f} s")

    from diagnose import Diagnoser, diagnose_log

    long_log = write_teleop_log(root / "ten-minutes.mcap", duration_s=600.0, sides=("left",), seed=990 + args.seed).path
    diag = Diagnoser.load(cal)
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        result = diagnose_log(long_log, diag, joint_topic=LEFT, reference_topic=LEAD, joints=list(ARM_JOINTS))
        times.append(time.perf_counter() - t0)
    print(f"read and diagnose a 10-minute 7-joint 50 Hz log ({len(result.end_s)} windows x 6 joints): "
          f"median {statistics.median(times):.2f} s of 3 (in process, model loaded)")


if __name__ == "__main__":
    main()
