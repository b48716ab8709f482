"""Benchmark: `jointdiag simulate` of 100 runs x 40 s at 100 Hz against the mcap writer's floor.

The floor is the ``mcap`` library's ``Writer.add_message`` writing the same number of
already-encoded /joint_states payloads of the same size (zstd chunks, CRCs, indexes): the
least any writer built on it could cost. Run: ``python tests/bench/bench_simulate.py``.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from mcap.writer import CompressionType, Writer

from replay.mcap import msgdefs
from replay.mcap.cdr import JointStateLayout, encode_joint_states

RUNS, SAMPLES = 100, 4000


def floor_seconds(out_dir: Path) -> float:
    layout = JointStateLayout.build(["joint_1"])
    payloads = encode_joint_states(layout, np.arange(SAMPLES) * 10_000_000, *np.random.default_rng(0).standard_normal((3, SAMPLES, 1)))
    blobs = [bytes(p) for p in payloads]  # already encoded, outside the timing
    t0 = time.perf_counter()
    for r in range(RUNS):
        with open(out_dir / f"floor-{r}.mcap", "wb") as f:
            w = Writer(f, compression=CompressionType.ZSTD)
            w.start(profile="ros2")
            sid = w.register_schema(msgdefs.JOINT_STATE_TYPE, "ros2msg", msgdefs.JOINT_STATE.encode())
            cid = w.register_channel("/joint_states", "cdr", sid)
            for i, blob in enumerate(blobs):
                w.add_message(cid, i * 10_000_000, blob, i * 10_000_000)
            w.finish()
    return time.perf_counter() - t0


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        floor = floor_seconds(tmp)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "diagnose.cli", "simulate", "--out", str(tmp / "sim"),
                        "--runs-per-fault", str(RUNS // 10)], check=True, stdout=subprocess.DEVNULL)
        ours = time.perf_counter() - t0
    msgs = RUNS * SAMPLES
    print(f"floor  mcap Writer.add_message, {msgs:,} pre-encoded JointState: {floor:6.2f} s  {msgs / floor:10,.0f} msg/s")
    print(f"ours   jointdiag simulate (whole CLI, simulate + encode + write /joint_states, /joint_command):"
          f" {ours:6.2f} s  {msgs / ours:10,.0f} JointState samples/s")
    print(f"ratio  ours / floor = {ours / floor:.2f} (goal <= 2.5)")


if __name__ == "__main__":
    main()
