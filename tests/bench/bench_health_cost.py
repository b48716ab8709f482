"""Issue 10's cost target: what the health check's own detectors add to the diagnosis of a log.

    python tests/bench/bench_health_cost.py MODEL-J6.pt [--joints 6] [--runs 4] [--duration 60] [--rounds 4]

MODEL-J6.pt: a model of randomised arms of ``--joints`` joints (``model-j6-*.pt`` of ``jointdiag bench
--transfer``; on one joint the signature is no detector, only its gain share names a reading's fault).
One arm is drawn inside the ranges from a seed no test or bench uses; the model is calibrated on 10
normal runs of 60 s of it (``jointdiag calibrate``), then ``diagnose_log`` of ``--runs`` normal runs
is timed in process, alternating, with the sensor signature and the reading's noise and with both
switched off (every joint's scores 0: what the diagnosis costs without those detectors; the rest of
the health check is a few sums and threshold comparisons on values the diagnosis computes anyway).
Prints the best and median of the rounds and the ratio; set OPENBLAS_NUM_THREADS=1 and run it on an
idle machine.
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

import diagnose.preprocess
from diagnose import Diagnoser, diagnose_log
from diagnose.preprocess import NOT_POINTED, TorqueModel
from replay import NORMAL, SimulationConfig, draw_arms, simulate_folder

SEED = 71_000


def _time(logs: list[Path], diag: Diagnoser) -> float:
    t0 = time.perf_counter()
    for log in logs:
        diagnose_log(log, diag)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("model", type=Path)
    ap.add_argument("--joints", type=int, default=6, help="the model's joints")
    ap.add_argument("--runs", type=int, default=4, help="normal runs diagnosed per round")
    ap.add_argument("--duration", type=float, default=60.0, help="seconds a run")
    ap.add_argument("--rounds", type=int, default=4, help="rounds of each, alternating")
    args = ap.parse_args()
    arm = draw_arms(1, args.joints, SEED)[0]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        config = SimulationConfig(duration_s=args.duration, joints=args.joints)
        simulate_folder(tmp / "calib", [NORMAL], 10, config, seed=SEED + 1, arms=[arm], progress=False)
        runs = simulate_folder(tmp / "runs", [NORMAL], args.runs, config, seed=SEED + 2, arms=[arm],
                               progress=False).files
        cal = tmp / "robot.pt"
        subprocess.run([sys.executable, "-m", "diagnose.cli", "calibrate", str(args.model), str(tmp / "calib"),
                        "--out", str(cal)], check=True, stdout=subprocess.DEVNULL)
        diag = Diagnoser.load(cal)
        with_signature, with_noise = TorqueModel.signature_scores, diagnose.preprocess.reading_noise_scores

        def without_signature(self, res, spans, residual=None):
            return (np.zeros((len(res.time_ns), self.joints, len(spans))),
                    np.full((len(res.time_ns), self.joints), NOT_POINTED), np.zeros((len(res.time_ns), self.joints)))

        def without_noise(position, step=1):
            return np.zeros(len(position))

        _time(runs[:1], diag)  # one-off costs (imports, torch's first call)
        times: dict[str, list[float]] = {"with": [], "without": []}
        for _ in range(args.rounds):
            for name, impl in (("with", (with_signature, with_noise)), ("without", (without_signature, without_noise))):
                TorqueModel.signature_scores, diagnose.preprocess.reading_noise_scores = impl
                times[name].append(_time(runs, diag))
        TorqueModel.signature_scores, diagnose.preprocess.reading_noise_scores = with_signature, with_noise
    best = {k: min(v) for k, v in times.items()}
    median = {k: statistics.median(v) for k, v in times.items()}
    print(f"{args.runs} normal runs of {args.duration:g} s, {args.joints} joints, arm {arm.arm_id}, "
          f"{args.rounds} rounds alternating")
    for k in times:
        print(f"  {k:>7} the sensor signature and the reading's noise: best {best[k]:.3f} s, median {median[k]:.3f} s")
    print(f"the two add {100 * (best['with'] / best['without'] - 1):+.1f} % (best), "
          f"{100 * (median['with'] / median['without'] - 1):+.1f} % (median) to diagnose_log (target <= 20 %)")


if __name__ == "__main__":
    main()
