"""Benchmark: the detection delay of mid-run onsets, a model trained on whole-run faults against one trained
on half whole-run, half mid-run onsets (``simulate --onset random``).

Both train a ResNet (20 epochs, patience 5) on 8 drawn 1-joint arms (16 runs of each fault: all whole-run,
or 8 whole-run and 8 with random onsets; 3 normal runs an arm; 40 s, 10 dB), then, on each of 2 held-out
arms calibrated on 6 normal runs: 2 runs of each fault starting at 17 s (the delay from the onset to the
correct run verdict, or missed) and 2 whole-run runs of every class (window accuracy). Arms and seeds are
development ones (80,001 / 80,101), not the transfer benchmark's.

Run: ``python tests/bench/bench_onset.py [--seeds 0,1] [--data DIR]`` (about 1.5 min a model here).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the CLI: numpy's BLAS threads spin beside torch's
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import numpy as np  # noqa: E402

from diagnose import TrainConfig, diagnose_log, fit_on_windows, load_windows  # noqa: E402
from diagnose.calibrate import calibrate, load_calibration  # noqa: E402
from replay import FAULTS, NORMAL, SimulationConfig, draw_arms, simulate_folder  # noqa: E402

CONFIG = SimulationConfig(duration_s=40.0, joints=1)
FAULTY = [f for f in FAULTS if f != NORMAL]
TEST_ONSET_S = 17.0


def folder(path: Path, faults, runs: int, arms, seed: int, **kw) -> Path:
    if not path.exists():
        simulate_folder(path, list(faults), runs, CONFIG, fault_joint="random", seed=seed, arms=arms, progress=False,
                        **kw)
    return path


def training_set(data: Path, onsets: bool) -> Path:
    arms = draw_arms(8, 1, 80_001)
    if not onsets:
        return folder(data / "train-whole", FAULTS, 16, arms, 80_001, normal_runs=3)
    path = data / "train-onsets"
    if not path.exists():
        folder(path.with_suffix(".part"), FAULTS, 8, arms, 80_001, normal_runs=3)
        simulate_folder(path.with_suffix(".part"), FAULTY, 8, CONFIG, onset_s="random", fault_joint="random",
                        seed=80_002, arms=arms, progress=False)
        path.with_suffix(".part").rename(path)
    return path


def measure(data: Path, onsets: bool, seed: int) -> list[dict]:
    train = load_windows(training_set(data, onsets), "multi", 216, 76, progress=False)
    diag = fit_on_windows(train, "resnet", "multi", train_cfg=TrainConfig(epochs=20, patience=5, seed=seed),
                          progress=False).diagnoser
    rows = []
    for k, arm in enumerate(draw_arms(2, 1, 80_101)):
        cal, _ = calibrate(diag, load_calibration(diag, folder(data / f"calib-{k}", [NORMAL], 6, [arm], 80_110 + k),
                                                  progress=False))
        delays, missed = [], 0
        for f in sorted(folder(data / f"onset-{k}", FAULTY, 2, [arm], 80_120 + k, onset_s=TEST_ONSET_S).glob("*.mcap")):
            joint = next(j for j in diagnose_log(f, cal).summary()["per_joint"] if j["truth"] not in (None, "F10"))
            if joint["detection_delay_s"] is None:
                missed += 1
            else:
                delays.append(joint["detection_delay_s"])
        ws = cal.windows(cal.read_logs(folder(data / f"test-{k}", FAULTS, 2, [arm], 80_130 + k), progress=False))
        verdict = cal.assess_windows(ws)[2]
        rows.append({"arm": arm.arm_id, "accuracy": float((verdict == ws.y).mean()), "median": float(np.median(delays)),
                     "max": max(delays), "missed": missed, "runs": len(delays) + missed})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="0,1", help="training seeds (default: 0,1)")
    ap.add_argument("--data", default=None, help="keep the simulated logs here (default: a temporary folder)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(args.data or tmp)
        print("| training set | seed | arm | calibrated window accuracy (%) | delay median / max (s) | missed |")
        print("|---|---|---|---|---|---|")
        for seed in (int(s) for s in args.seeds.split(",")):
            for onsets in (False, True):
                for r in measure(data, onsets, seed):
                    name = "half mid-run onsets" if onsets else "whole-run faults"
                    print(f"| {name} | {seed} | {r['arm']} | {100 * r['accuracy']:.2f} | {r['median']:.2f} / "
                          f"{r['max']:.2f} | {r['missed']} of {r['runs']} |", flush=True)


if __name__ == "__main__":
    main()
