"""Benchmark: read a 10-minute dual-arm teleoperation log (7 joints, ~50 Hz with jitter and holes) and window it.

The log is tests/robots.py's: per arm a leader and a follower JointState topic (the leaders log the
torque they command, so every input channel exists), two camera-info topics beside. Timed, each
the median of --repeats runs in this process:

- ``read_arm_logs`` of both arms (followers, leaders as references), all 7 joints;
- that plus resampling to 100 Hz and cutting the multi-channel windows (216 samples every 29)
  of both arms: what a diagnosis reads before the model runs;
- ``describe_log`` (``jointdiag inspect``: every topic counted, four topics summarised, pairs);
- the yardstick, in the same run: the ``mcap`` library's reader iterating every message of the
  file without decoding them.

Run: ``python tests/bench/bench_robot_read.py [--minutes 10] [--repeats 3] [--log PATH]``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/robots.py

from robots import write_teleop_log  # noqa: E402

from replay import MULTI_CHANNELS, describe_log, read_arm_logs, resample, window_log  # noqa: E402

OPTIONS = {"joint_topic": "/robot/*_follow/joint_states", "reference_topic": "/robot/*_lead/joint_states"}


def timed(fn, repeats: int) -> tuple[object, float]:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return out, statistics.median(times)


def read_and_window(path: Path):
    arms = read_arm_logs(path, **OPTIONS)
    return [window_log(resample(a, 100.0), MULTI_CHANNELS, 216, 29, path) for a in arms]


def iterate_mcap(path: Path) -> int:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return sum(1 for _ in make_reader(f).iter_messages(log_time_order=False))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--log", type=Path, help="write the log here (kept) instead of a temporary folder")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = args.log or Path(tmp) / "teleop.mcap"
        if not path.exists():
            t0 = time.perf_counter()
            duration = args.minutes * 60
            holes = [(s, 0.09) for s in range(7, int(duration), 13)]
            w = write_teleop_log(path, duration_s=duration, leader_effort=True, holes=holes)
            print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB, {sum(w.counts.values()):,} messages) "
                  f"in {time.perf_counter() - t0:.1f} s")
        arms, t_read = timed(lambda: read_arm_logs(path, **OPTIONS), args.repeats)
        wins, t_win = timed(lambda: read_and_window(path), args.repeats)
        _, t_inspect = timed(lambda: describe_log(path), args.repeats)
        n, t_yard = timed(lambda: iterate_mcap(path), args.repeats)
        samples = sum(len(a) for a in arms)
        print(f"{len(arms)} arms x {len(arms[0].names)} joints, {samples:,} follower samples, "
              f"{sum(w.x.shape[1] for w in wins):,} windows per joint")
        print(f"read_arm_logs (both arms with references)      {t_read:6.2f} s")
        print(f"  + resample to 100 Hz and multi-channel windows {t_win:6.2f} s")
        print(f"describe_log (jointdiag inspect)               {t_inspect:6.2f} s")
        print(f"yardstick: mcap reader iterating {n:,} messages {t_yard:6.2f} s "
              f"(read + windows = {t_win / t_yard:.2f}x the yardstick)")


if __name__ == "__main__":
    main()
