"""Benchmark: `jointdiag batch` with 1 and 2 workers, and its peak memory against the number of logs.

1. Throughput: 1,000 simulated runs of 40 s (50,000 windows), the whole CLI (Python start-up,
   imports, the batch, the tables), with 1 and with 2 workers in pairs (1, 2, 1, 2, ...) so that
   each ratio compares runs made moments apart on a machine whose speed drifts. With
   ``--baseline TREE`` (a checkout of another commit, e.g. ``git worktree add TREE main``) that
   code runs in the same pairs, on the same logs. Each pair also times a yardstick, a fixed
   one-thread torch convolution loop run alone and then twice at once: its 1 -> 2 ratio is what
   this machine's two cores give to two processes at that moment (2.0 on two free cores; less
   where the cores share a host's physical core or its memory bandwidth with other tenants).
2. Memory: the peak RSS of the batch process (the largest process) at 1,000 and 10,000 runs of
   5 s: the count of logs is what could make it grow, short logs keep it cheap. With
   ``--baseline`` that code is measured too, right after this tree's, on the same logs.

Needs a model: ``jointdiag demo`` leaves one in recordings/demo/resnet.pt.
Run: ``python tests/bench/bench_batch.py [--model PATH] [--runs 1000] [--pairs 2] [--baseline TREE]
[--baseline-model PATH] [--memory 1000,10000] [--memory-workers 1,2] [--precision bf16] [--data DIR]``.
An older tree may not read this tree's checkpoints: ``--baseline-model`` is one trained by that tree.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from replay import FAULTS, SimulationConfig, simulate_folder  # noqa: E402

# A fresh wrapper process per run, so the peak RSS of its children is this batch's alone.
WRAPPER = ("import json, resource, subprocess, sys; p = subprocess.run(sys.argv[1:], check=True, "
           "capture_output=True, text=True); u = resource.getrusage(resource.RUSAGE_CHILDREN); "
           "print(json.dumps({'rss_mb': u.ru_maxrss / 1024, 'cpu_s': u.ru_utime + u.ru_stime, "
           "'summary': json.loads(p.stdout)}))")


def batch(tree: Path, logs: Path, model: str, out: Path, workers: int, precision: str | None = None) -> dict:
    """One `jointdiag batch --json` of the code in ``tree``: wall seconds, the batch's own seconds, the CPU
    seconds of all its processes, peak RSS."""
    import shutil

    shutil.rmtree(out, ignore_errors=True)
    cmd = [sys.executable, "-c", WRAPPER, sys.executable, "-m", "diagnose.cli", "batch", str(logs), "--model", model,
           "--out", str(out), "--workers", str(workers), "--json"] + (["--precision", precision] if precision else [])
    env = dict(os.environ, PYTHONPATH=str(tree))
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, check=True, capture_output=True, text=True, cwd=tree, env=env)
    wall = time.perf_counter() - t0
    r = json.loads(proc.stdout)
    return {"wall_s": wall, "batch_s": r["summary"]["seconds"], "cpu_s": r["cpu_s"], "rss_mb": r["rss_mb"],
            "runs": r["summary"]["runs"]}


# The yardstick: the batch's own hot loop in miniature (a conv layer on windows, one torch thread).
YARDSTICK = ("import time, torch; torch.set_num_threads(1); x = torch.randn(256, 8, 216); "
             "c = torch.nn.Conv1d(8, 64, 7, padding=3); torch.inference_mode().__enter__(); [c(x) for _ in range(20)]; "
             "t = time.perf_counter(); [c(x) for _ in range(300)]; print(time.perf_counter() - t)")


def yardstick_scaling() -> float:
    """The yardstick's 1 -> 2 process throughput ratio: 2 x (its time alone, the mean of a run before and
    one after) / (its time two at once)."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    run = [sys.executable, "-c", YARDSTICK]

    def alone() -> float:
        return float(subprocess.run(run, check=True, capture_output=True, text=True, env=env).stdout)

    before = alone()
    pair = [subprocess.Popen(run, stdout=subprocess.PIPE, text=True, env=env) for _ in range(2)]
    together = max(float(p.communicate()[0]) for p in pair)
    return (before + alone()) / together


def simulated(folder: Path, runs: int, duration_s: float) -> Path:
    if len(list(folder.glob("*.mcap"))) < runs:
        t0 = time.perf_counter()
        simulate_folder(folder, list(FAULTS), runs // len(FAULTS), SimulationConfig(duration_s=duration_s), seed=9,
                        progress=False)
        print(f"simulated {runs} runs of {duration_s:g} s in {time.perf_counter() - t0:.0f} s", flush=True)
    return folder


def _nested(folder: Path, counts: list[int]) -> dict[int, Path]:
    """Folders of the first ``c`` logs of ``folder`` (links), for each count ``c``, the same share of every
    fault in each (run 0 of every fault, then run 1, ...): only the count of logs differs between them, not
    which faults the code meets (in name order the first 1,000 were all F1, and a kind of log met only
    in the larger folder moved its peak by 3 MB)."""
    logs = sorted(folder.glob("*.mcap"), key=lambda f: (f.stem.rsplit("-", 1)[-1], f.name))
    out = {}
    for c in counts:
        sub = folder.parent / f"{folder.name}-mixed-{c}"
        if not sub.exists():
            sub.mkdir()
            for f in logs[:c]:
                (sub / f.name).symlink_to(f)
        out[c] = sub
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", default="recordings/demo/resnet.pt")
    ap.add_argument("--runs", type=int, default=1000, help="40-s runs for the throughput (0: skip it)")
    ap.add_argument("--pairs", type=int, default=2, help="pairs of 1- and 2-worker runs")
    ap.add_argument("--baseline", type=Path, help="a checkout of other code to run in the same pairs")
    ap.add_argument("--baseline-model", help="the model the baseline reads (default: --model)")
    ap.add_argument("--memory", default="1000,10000", help="counts of 5-s runs for the memory ('': skip it)")
    ap.add_argument("--memory-workers", default="1,2", help="the workers of each memory row")
    ap.add_argument("--precision", choices=("fp32", "bf16"), help="passed on to this tree's batch")
    ap.add_argument("--data", default=None, help="keep the simulated logs here (default: a temporary folder)")
    args = ap.parse_args()
    model = str(Path(args.model).resolve())
    baseline_model = str(Path(args.baseline_model).resolve()) if args.baseline_model else model
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(args.data or tmp)
        out = Path(tmp) / "out"
        if args.runs:
            logs = simulated(data / f"runs-40s-{args.runs}", args.runs, 40.0)
            trees = {"this tree" + (f" ({args.precision})" if args.precision else ""): (ROOT, args.precision, model)}
            if args.baseline:
                trees["baseline"] = (args.baseline.resolve(), None, baseline_model)
            times: dict = {(name, w): [] for name in trees for w in (1, 2)}
            machine = []
            for _ in range(args.pairs):
                machine.append(yardstick_scaling())
                print(f"yardstick, 1 -> 2 processes: {machine[-1]:.2f}", flush=True)
                for name, (tree, precision, tree_model) in trees.items():
                    for w in (1, 2):
                        r = batch(tree, logs, tree_model, out, w, precision)
                        times[name, w].append(r)
                        print(f"{name}, {w} worker(s): {r['wall_s']:.1f} s, CPU {r['cpu_s']:.1f} s", flush=True)
            print(f"\n{args.runs} runs of 40 s, whole CLI, {args.pairs} pairs (median; batch = the batch's own time "
                  "without start-up and tables; CPU = user + system seconds of all its processes)")
            print("| code | workers | wall (s) | logs/s | batch (s) | CPU (s) | speed-up 1 -> 2 workers (pairs) |")
            print("|---|---|---|---|---|---|---|")
            for name in trees:
                ratios = [a["wall_s"] / b["wall_s"] for a, b in zip(times[name, 1], times[name, 2])]
                for w in (1, 2):
                    wall = statistics.median(r["wall_s"] for r in times[name, w])
                    inner = statistics.median(r["batch_s"] for r in times[name, w])
                    cpu = statistics.median(r["cpu_s"] for r in times[name, w])
                    ratio = " ".join(f"{x:.2f}" for x in ratios) if w == 2 else ""
                    print(f"| {name} | {w} | {wall:.1f} | {args.runs / wall:.1f} | {inner:.1f} | {cpu:.1f} | {ratio} |")
            if args.baseline:
                for w in (1, 2):
                    this = next(iter(trees))
                    gains = [b["wall_s"] / a["wall_s"] for a, b in zip(times[this, w], times["baseline", w])]
                    print(f"throughput against the baseline, {w} worker(s), pair by pair: "
                          + " ".join(f"{g:.2f}x" for g in gains))
            print("the machine's own 1 -> 2 processes (yardstick), pair by pair: "
                  + " ".join(f"{m:.2f}" for m in machine) + f" (median {statistics.median(machine):.2f})")
        counts = [int(c) for c in args.memory.split(",") if c]
        if counts:
            print(f"\npeak memory, runs of 5 s (largest process; {', '.join(map(str, counts))} logs)")
            print("| code | workers | " + " | ".join(f"{c:,} logs: MB (wall)" for c in counts) + " | growth (MB) |")
            print("|---|---|" + "---|" * len(counts) + "---|")
            folders = _nested(simulated(data / f"runs-5s-{max(counts)}", max(counts), 5.0), counts)
            trees = {"this tree": (ROOT, args.precision, model)}
            if args.baseline:
                trees["baseline"] = (args.baseline.resolve(), None, baseline_model)
            for w in (int(x) for x in args.memory_workers.split(",")):
                for name, (tree, precision, tree_model) in trees.items():
                    print(f"| {name} | {w} |", end="", flush=True)
                    rss = []
                    for c in counts:
                        r = batch(tree, folders[c], tree_model, out, w, precision)
                        rss.append(r["rss_mb"])
                        print(f" {r['rss_mb']:.1f} ({r['wall_s']:.0f} s) |", end="", flush=True)
                    print(f" {rss[-1] - rss[0]:+.1f} |", flush=True)


if __name__ == "__main__":
    main()
