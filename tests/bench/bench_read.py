"""Benchmark: read a one-million-message JointState log (6 joints) into numpy.

Compares ``replay.read_joint_log`` (bulk path) with Rerun's Rust MCAP reader
(``rerun.chunk.McapReader``, ros2msg decoder) collecting the same arrays, in pairs run back to
back (alternating which goes first), and times the general ``mcap_ros2`` fallback once.
Run: ``python tests/bench/bench_read.py [--messages N] [--repeats K]``.
"""

from __future__ import annotations

import argparse
import statistics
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


def paired(ours, theirs, repeats: int) -> list[tuple[float, float]]:
    """(our time, their time) per repetition, the two run back to back in alternating order.

    On a shared, noisy machine the speed drifts between runs; a pair run close together sees
    nearly the same machine, so the ratio within a pair is the figure to trust (and its median).
    """
    pairs = []
    for k in range(repeats):
        if k % 2 == 0:
            t_ours, t_theirs = timed(ours)[1], timed(theirs)[1]
        else:
            t_theirs, t_ours = timed(theirs)[1], timed(ours)[1]
        pairs.append((t_ours, t_theirs))
    return pairs


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--messages", type=int, default=1_000_000)
    ap.add_argument("--general", type=int, default=100_000, help="messages for the (slow) general path")
    ap.add_argument("--repeats", type=int, default=7, help="timed pairs of (ours, Rerun's) after a warm-up")
    args = ap.parse_args()
    n = args.messages
    with tempfile.TemporaryDirectory() as tmp:
        big, small = Path(tmp) / "big.mcap", Path(tmp) / "small.mcap"
        write_log(big, n)
        write_log(small, args.general)
        log = read_joint_log(big)  # warm-up (page cache, imports), and the check that both read the same
        assert log.decoded_bulk == n
        rr = read_rerun(big)
        for field in ("position", "velocity", "effort"):
            np.testing.assert_array_equal(rr[f"/joint_states/{field}"], getattr(log, field))  # same numbers
        del log, rr
        pairs = paired(lambda: read_joint_log(big), lambda: read_rerun(big), args.repeats)
        gen, t_gen = timed(read_joint_log, small, fast=False)
        assert gen.decoded_general == args.general
    print(f"file: {n:,} JointState messages, 6 joints, 500 Hz, zstd chunks; {args.repeats} pairs in alternating "
          f"order after a warm-up")
    print("pair  read_joint_log (bulk)  Rerun McapReader  ratio (Rerun time / ours)")
    for k, (t_ours, t_rr) in enumerate(pairs):
        print(f"{k + 1:4d}  {t_ours:10.3f} s           {t_rr:10.3f} s     {t_rr / t_ours:6.2f}")
    ratios = [t_rr / t_ours for t_ours, t_rr in pairs]
    med_ours, med_rr = statistics.median(p[0] for p in pairs), statistics.median(p[1] for p in pairs)
    print(f"median: read_joint_log (bulk) {med_ours:.3f} s = {n / med_ours:,.0f} msg/s; Rerun McapReader (Rust, "
          f"ros2msg) {med_rr:.3f} s = {n / med_rr:,.0f} msg/s")
    print(f"ratio of throughputs, ours / Rerun's: median {statistics.median(ratios):.2f} "
          f"(min {min(ratios):.2f}, max {max(ratios):.2f}; goal >= 1.0)")
    print(f"general fallback (fast=False): {t_gen:.2f} s = {args.general / t_gen:,.0f} msg/s ({args.general:,} msgs)")


if __name__ == "__main__":
    main()
