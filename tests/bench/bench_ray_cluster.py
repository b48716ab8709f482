"""Benchmark: `jointdiag batch --engine ray` on a real two-node Ray cluster, against the local pool.

Starts a head node (``ray start --head --port P``) and a second node (``ray start --address
127.0.0.1:P``) on this machine, one CPU each, both given 127.0.0.1 (Ray still binds every
interface), runs ``jointdiag batch LOGS --engine ray --ray-address 127.0.0.1:P --workers 2`` (one
actor a node) and ``jointdiag batch LOGS --workers 2`` (the local pool), and checks that both give
the same tables. Bounded by ``--timeout``; it always stops the two nodes it started, every
process of their sessions by id, so another Ray on the same machine is left alone. ``--ray-stop``
also runs ``ray stop``, which ends every Ray process of the machine: use it only on your own.
Needs a model: ``jointdiag demo`` leaves one in recordings/demo/resnet.pt.
Run: ``python tests/bench/bench_ray_cluster.py [--model PATH] [--runs 200] [--timeout 600] [--ray-stop]``.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

import polars as pl  # noqa: E402

from replay import FAULTS, SimulationConfig, simulate_folder  # noqa: E402

RAY = str(Path(sys.executable).with_name("ray"))
ENV = dict(os.environ, RAY_USAGE_STATS_ENABLED="0", PYTHONPATH=str(ROOT))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_node(args: list[str], log: Path, deadline: float) -> subprocess.Popen:
    """``ray start ... --block`` in a session of its own; returns once the node is up."""
    proc = subprocess.Popen([RAY, "start", *args, "--node-ip-address", "127.0.0.1", "--num-cpus", "1",
                             "--disable-usage-stats", "--block"], env=ENV, start_new_session=True,
                            stdout=open(log, "w"), stderr=subprocess.STDOUT)
    while "Ray runtime started" not in log.read_text():
        if proc.poll() is not None or time.time() > deadline:
            raise RuntimeError(f"ray start {' '.join(args)} failed:\n{log.read_text()[-2000:]}")
        time.sleep(0.5)
    return proc


def stop_node(proc: subprocess.Popen, grace_s: float = 20.0) -> None:
    """SIGTERM, then SIGKILL, to every process in the node's session (the ones this script started)."""
    def members() -> list[int]:
        out = []
        for p in os.listdir("/proc"):
            if p.isdigit():
                try:
                    if os.getsid(int(p)) == proc.pid:
                        out.append(int(p))
                except OSError:  # ended meanwhile
                    pass
        return out

    for sig in (signal.SIGTERM, signal.SIGKILL):
        for pid in members():
            try:
                os.kill(pid, sig)
            except OSError:
                pass
        end = time.time() + grace_s
        while members() and time.time() < end:
            time.sleep(0.2)
        proc.poll()
        if not members():
            return


def batch(logs: Path, model: str, out: Path, timeout: float, *extra: str) -> tuple[float, dict]:
    cmd = [sys.executable, "-m", "diagnose.cli", "batch", str(logs), "--model", model, "--out", str(out),
           "--workers", "2", "--json", *extra]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=ENV, cwd=ROOT, timeout=max(1.0, timeout))
    if proc.returncode:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr[-2000:]}")
    return time.perf_counter() - t0, json.loads(proc.stdout)


def tables(out: Path) -> tuple[pl.DataFrame, pl.DataFrame]:
    return (pl.read_parquet(out / "runs.parquet").drop("processing_s").sort("file"),
            pl.read_parquet(out / "windows.parquet").sort("file", "joint", "end_s"))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", default="recordings/demo/resnet.pt")
    ap.add_argument("--runs", type=int, default=200, help="simulated runs of 40 s")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds for the whole benchmark")
    ap.add_argument("--ray-stop", action="store_true", help="also run `ray stop` at the end (every Ray process!)")
    args = ap.parse_args()
    deadline = time.time() + args.timeout
    model = str(Path(args.model).resolve())
    nodes: list[subprocess.Popen] = []
    with tempfile.TemporaryDirectory(prefix="jd-ray-") as tmp:
        tmp = Path(tmp)
        logs = tmp / "logs"
        simulate_folder(logs, list(FAULTS), max(1, args.runs // len(FAULTS)), SimulationConfig(), seed=9, progress=False)
        try:
            port = free_port()
            t0 = time.perf_counter()
            nodes.append(start_node(["--head", "--port", str(port), "--include-dashboard", "false",
                                     "--temp-dir", str(tmp / "ray")], tmp / "head.log", deadline))
            nodes.append(start_node(["--address", f"127.0.0.1:{port}"], tmp / "node.log", deadline))
            cluster_s = time.perf_counter() - t0
            ray_s, ray_summary = batch(logs, model, tmp / "ray-out", deadline - time.time(), "--engine", "ray",
                                       "--ray-address", f"127.0.0.1:{port}")
            local_s, local_summary = batch(logs, model, tmp / "local-out", deadline - time.time())
            same = all(a.equals(b) for a, b in zip(tables(tmp / "ray-out"), tables(tmp / "local-out")))
        finally:
            for node in reversed(nodes):  # the second node first: it reports to the head as it leaves
                stop_node(node)
            if args.ray_stop:
                subprocess.run([RAY, "stop"], env=ENV, timeout=60)
    n = ray_summary["runs"]
    print(f"{n} runs of 40 s, 2 workers; a two-node cluster started in {cluster_s:.1f} s (not counted below)")
    print("| engine | whole CLI (s) | batch (s) | logs/s |")
    print("|---|---|---|---|")
    rows = (("ray, 2 nodes x 1 actor", ray_s, ray_summary), ("local, main + 1 helper", local_s, local_summary))
    for name, wall, s in rows:
        print(f"| {name} | {wall:.1f} | {s['seconds']:.1f} | {n / wall:.1f} |")
    print(f"same tables: {same}; ray / local: {ray_s / local_s:.2f}x the time")
    if not same:
        sys.exit(1)


if __name__ == "__main__":
    main()
