"""Benchmark: read a one-million-message JointState log (6 joints) into numpy.

Compares ``replay.read_joint_log`` (bulk path and the general ``mcap_ros2`` fallback) with
Rerun's Rust MCAP reader (``rerun.chunk.McapReader``, ros2msg decoder) collecting the same
arrays. Run: ``python tests/bench/bench_read.py [--messages N]``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow as pa

from replay.mcap import msgdefs
from replay.mcap.cdr import JointStateLayout, encode_joint_states
from replay import read_joint_log
from replay.mcap.writer import Stream, write_mcap

JOINTS = [f"arm_joint_{i}" for i in range(1, 7)]


def write_log(path: Path, n: int) -> None:
    rng = np.random.default_rng(0)
    t = 1_700_000_000 * 10**9 + np.arange(n, dtype=np.int64) * 2_000_000  # 500 Hz
    layout = JointStateLayout.build(JOINTS, "base_link")
    payloads = encode_joint_states(layout, t, *rng.standard_normal((3, n, 6)))
    write_mcap(path, t, [Stream("/joint_states", msgdefs.JOINT_STATE_TYPE, msgdefs.JOINT_STATE, payloads)])


def read_rerun(path: Path) -> dict[str, np.ndarray]:
    import rerun.chunk as rc

    reader = rc.McapReader(path, decoders=["ros2msg"], recover=True)
    cols: dict[str, list] = {}
    for chunk in reader.stream():
        entity = str(chunk.entity_path)
        if entity.startswith("/joint_states/"):  # /joint_states/position, .../velocity, .../effort
            batch = chunk.to_record_batch()
            cols.setdefault(entity, []).append((batch.column("message_log_time"), batch.column("Scalars:scalars")))
    out = {}
    for entity, parts in cols.items():
        t = pa.chunked_array([p[0] for p in parts]).combine_chunks()
        v = pa.chunked_array([p[1] for p in parts]).combine_chunks()
        while pa.types.is_list(v.type) or pa.types.is_large_list(v.type) or pa.types.is_fixed_size_list(v.type):
            v = v.flatten()
        out[entity] = v.to_numpy(zero_copy_only=False).reshape(len(t), -1)
    return out


def timed(fn, *a, **kw):
    t0 = time.perf_counter()
    out = fn(*a, **kw)
    return out, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--messages", type=int, default=1_000_000)
    ap.add_argument("--general", type=int, default=100_000, help="messages for the (slow) general path")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        big, small = Path(tmp) / "big.mcap", Path(tmp) / "small.mcap"
        write_log(big, args.messages)
        write_log(small, args.general)
        log, t_ours = timed(read_joint_log, big)
        assert log.decoded_bulk == args.messages
        rr, t_rr = timed(read_rerun, big)
        np.testing.assert_array_equal(rr["/joint_states/effort"], log.effort)  # same numbers
        gen, t_gen = timed(read_joint_log, small, fast=False)
        assert gen.decoded_general == args.general
    n = args.messages
    print(f"file: {n:,} JointState messages, 6 joints, 500 Hz, zstd chunks")
    print(f"jointdiag read_joint_log (bulk)   {t_ours:6.2f} s  {n / t_ours:12,.0f} msg/s")
    print(f"rerun McapReader (Rust, ros2msg)  {t_rr:6.2f} s  {n / t_rr:12,.0f} msg/s  ({', '.join(sorted(rr))})")
    print(f"jointdiag general fallback        {t_gen:6.2f} s  {args.general / t_gen:12,.0f} msg/s  ({args.general:,} msgs)")
    print(f"ratio ours / rerun = {t_rr / t_ours:.2f} of rerun's throughput (goal >= 0.5)")


if __name__ == "__main__":
    main()
