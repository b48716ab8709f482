"""Benchmark: wall time until the validation accuracy first reaches 99 %, per deep model.

The paper's second claim (ResNet 2.5 T against LSTM 12 T). Same data as ``jointdiag bench``:
20 runs a class of 40 s at 10 dB, split 7:2:1 by run, windows of 216 every 76 samples
(7,000 training windows). Run on an otherwise idle machine:
``python tests/bench/bench_time_to_accuracy.py [--models resnet,cnn,lstm] [--epochs 40]``.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from diagnose import TrainConfig
from diagnose import fit_on_windows, load_windows
from replay import FAULTS
from replay import simulate_folder
from replay import SimulationConfig


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--models", default="resnet,cnn,lstm")
    ap.add_argument("--epochs", type=int, default=40)
    ap.add_argument("--lstm-epochs", type=int, default=20)
    ap.add_argument("--data", default=None, help="a folder of training logs (default: simulate them)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(args.data) if args.data else Path(tmp) / "train"
        if not args.data:
            simulate_folder(data, list(FAULTS), 20, SimulationConfig(), seed=0, progress=False)
        ws = load_windows(data, "multi", 216, 76, progress=False)
        rows = []
        for kind in args.models.split(","):
            epochs = args.lstm_epochs if kind == "lstm" else args.epochs
            res = fit_on_windows(ws, kind, "multi", "run", TrainConfig(epochs=epochs, patience=epochs, seed=0),
                                 progress=False)
            hist = res.diagnoser.classifier.history
            hit = next((r for r in hist if r["val_acc"] >= 0.99), None)
            rows.append((kind, len(res.train_idx), hist[-1]["seconds"] / len(hist), hit, max(r["val_acc"] for r in hist),
                         len(hist)))
    for kind, n, per_epoch, hit, best, epochs in rows:
        when = f"{hit['seconds']:6.1f} s (epoch {hit['epoch']})" if hit else f"never in {epochs} epochs"
        print(f"{kind:6}  {n:,} training windows  {per_epoch:5.1f} s/epoch  99 % validation after {when}  "
              f"best {100 * best:.2f} %")


if __name__ == "__main__":
    main()
