"""The bench's trials: the plan, the simulated pools, one journalled training run per trial, inference speed.

Every model is trained on runs simulated with one seed and tested on runs simulated with
another, never seen in training. Finished trials are appended to ``trials.jsonl``: an
interrupted bench resumes where it stopped.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import torch

from replay import FAULTS, SimulationConfig, simulate_folder

from ..kinds import MODEL_KINDS
from ..dataset import load_windows
from ..diagnoser import fit_on_windows
from ..metrics import evaluate_predictions
from ..models import ArchConfig, build_network, flops_per_window, inference_network, precision_context
from ..preprocess import residual_channels
from ..train import TrainConfig

TARGET = 0.99  # validation accuracy for "time to accuracy"


@dataclass
class BenchPlan:
    runs_per_fault: int = 20  # training pool (split 7:2:1 by run)
    test_runs_per_fault: int = 6  # other seed, never trained on
    duration_s: float = 40.0
    window: int = 216
    stride: int = 76  # 14 training runs a class x 50 windows = 7,000 training windows, the paper's size
    seeds: int = 5  # Table 3 and 4
    compare_seeds: int = 5  # split by window, fused input: the same seeds as Table 3
    epochs: int = 40
    patience: int = 5
    models: tuple[str, ...] = MODEL_KINDS
    snr_levels: tuple[float, ...] = (-5.0, 0.0, 5.0, 10.0, 15.0, 20.0)
    snr_seeds: int = 2
    train_seed: int = 0
    test_seed: int = 1_000_000


QUICK = BenchPlan(runs_per_fault=4, test_runs_per_fault=2, duration_s=12.0, stride=58, seeds=2, compare_seeds=1, epochs=3,
                  patience=3, snr_levels=(0.0, 10.0), snr_seeds=1)


def _stable_epoch(val_acc: list[float], tol: float = 0.01) -> int:
    """First epoch from which validation accuracy stays within ``tol`` of its best."""
    best = max(val_acc)
    for e in range(len(val_acc)):
        if all(v >= best - tol for v in val_acc[e:]):
            return e + 1
    return len(val_acc)


def _time_to(history: list[dict], target: float) -> float | None:
    for row in history:
        if row["val_acc"] >= target:
            return row["seconds"]
    return None


def matmul_gflops(n: int = 1024, reps: int = 20) -> float:
    a, b = torch.randn(n, n), torch.randn(n, n)
    a @ b
    t0 = time.perf_counter()
    for _ in range(reps):
        a @ b
    return 2 * n**3 * reps / (time.perf_counter() - t0) / 1e9


def inference_speed(kind: str, in_channels: int, length: int, batch: int = 256, reps: int = 10,
                    precision: str = "fp32", as_trained: bool = False) -> dict:
    """Windows/s of one forward pass over ``batch`` windows: on the inference path predictions take
    (``models.inference_network`` in ``precision``), or ``as_trained`` on the training modules (fp32)."""
    cfg = ArchConfig(kind=kind, in_channels=in_channels, length=length)
    net = build_network(cfg).eval()
    run = net if as_trained else inference_network(net)
    x = torch.randn(batch, in_channels, length)
    with torch.inference_mode(), precision_context(precision):
        run(x)
        t0 = time.perf_counter()
        for _ in range(reps):
            run(x)
        dt = (time.perf_counter() - t0) / reps
    flops = flops_per_window(net, cfg)
    return {"model": kind, "path": "as trained" if as_trained else "inference", "precision": precision,
            "windows_per_s": batch / dt, "mflop_per_window": flops / 1e6, "gflop_per_s": flops * batch / dt / 1e9}


class Trials:
    """Runs (or recalls from the journal) every trial of a plan; ``results`` holds them."""

    def __init__(self, out: Path, plan: BenchPlan, progress: bool = True):
        self.out, self.plan, self.progress = Path(out), plan, progress
        self.data = self.out / "data"
        self.results: dict = {"plan": json.loads(json.dumps(asdict(self.plan)))}  # as the journal stores it
        self._ws: dict = {}
        # Finished trials are kept in trials.jsonl: an interrupted bench resumes where it stopped.
        self.journal = self.out / "trials.jsonl"
        self.done: dict[str, dict] = {}
        if self.journal.exists():
            for line in self.journal.read_text().splitlines():
                try:
                    row = json.loads(line)
                except json.JSONDecodeError:
                    continue  # a line cut off by an interruption
                if row.get("plan") == self.results["plan"]:
                    self.done[row["key"]] = row

    def log(self, msg: str) -> None:
        if self.progress:
            print(f"[bench {time.strftime('%H:%M:%S')}] {msg}", flush=True)

    def folder(self, kind: str, snr: float) -> Path:
        p = self.plan
        runs, seed = (p.runs_per_fault, p.train_seed) if kind == "train" else (p.test_runs_per_fault, p.test_seed)
        path = self.data / f"{kind}-snr{snr:g}"
        if not path.exists():
            simulate_folder(path, list(FAULTS), runs, SimulationConfig(duration_s=p.duration_s, snr_db=snr),
                            seed=seed + int(10 * snr), progress=self.progress)
        return path

    def windows(self, kind: str, snr: float, input_name: str, stride: int | None = None):
        key = (kind, snr, input_name, stride)
        if key not in self._ws:
            self._ws[key] = load_windows(self.folder(kind, snr), input_name, self.plan.window,
                                         stride or self.plan.stride, progress=self.progress)
        return self._ws[key]

    def trial(self, kind: str, seed: int, input_name: str = "multi", split_how: str = "run", snr: float = 10.0) -> dict:
        key = f"{kind}/{seed}/{input_name}/{split_how}/{snr:g}"
        if key in self.done:
            return self.done[key]
        row = self._trial(kind, seed, input_name, split_how, snr)
        self.out.mkdir(parents=True, exist_ok=True)
        with open(self.journal, "a") as f:
            f.write(json.dumps({**row, "key": key, "plan": self.results["plan"]}, default=float) + "\n")
        return row

    def _trial(self, kind: str, seed: int, input_name: str, split_how: str, snr: float) -> dict:
        p = self.plan
        train = self.windows("train", snr, input_name)
        # The test set keeps the paper's dense stride: more windows, same runs.
        test = self.windows("test", snr, input_name, stride=29)
        cfg = TrainConfig(epochs=p.epochs, patience=p.patience, seed=seed)
        res = fit_on_windows(train, kind, input_name, split_how, cfg, progress=self.progress,
                             desc=f"{kind} seed {seed} {input_name}/{split_how} {snr:g} dB")
        diag = res.diagnoser
        hist = diag.classifier.history
        test_windows = diag.windows(test)  # the test runs through the trained model's own torque model
        test_acc = evaluate_predictions(test_windows.y, diag.predict_proba(test_windows.x))["accuracy"]
        row = {"model": kind, "seed": seed, "input": input_name, "split": split_how, "snr_db": snr,
               "train_acc": diag.metrics["train"]["accuracy"], "val_acc": diag.metrics["val"]["accuracy"],
               "test_acc": test_acc, "train_windows": len(res.train_idx), "test_windows": len(test_windows),
               "epochs": len(hist), "best_val_acc": max(r["val_acc"] for r in hist),
               "stable_epoch": _stable_epoch([r["val_acc"] for r in hist]), "train_seconds": res.seconds,
               "time_to_99_s": _time_to(hist, TARGET), "history": hist}
        self.log(f"{kind:6} seed {seed} {input_name}/{split_how} {snr:g} dB: train {100 * row['train_acc']:.2f} % "
                 f"val {100 * row['val_acc']:.2f} % test {100 * test_acc:.2f} % in {res.seconds:.0f} s")
        return row

    def report_only(self) -> dict:
        """Tables from the trials journalled so far, without training anything more."""
        self.results["trials"] = list(self.done.values())
        self.results["partial"] = True
        self._inference()
        self.results["seconds"] = sum(t["train_seconds"] for t in self.results["trials"])
        return self.results

    def _inference(self) -> None:
        channels = self.windows("train", 10.0, "multi").channels
        in_ch = len(channels + residual_channels(channels))
        kinds = [k for k in self.plan.models if k != "svm"]
        rows = [inference_speed(k, in_ch, self.plan.window, precision=prec) for k in kinds for prec in ("fp32", "bf16")]
        if "resnet" in kinds:  # the yardstick: the ResNet's training modules, as predictions ran before
            rows.insert(0, inference_speed("resnet", in_ch, self.plan.window, as_trained=True))
        matmul = matmul_gflops()
        for row in rows:
            row["of_matmul"] = row["gflop_per_s"] / matmul
        self.results["inference"] = {"matmul_gflop_per_s": matmul, "models": rows}

    def run(self) -> dict:
        p = self.plan
        torch.set_num_threads(max(1, torch.get_num_threads()))
        t0 = time.perf_counter()
        trials = []
        for kind in p.models:
            for seed in range(p.seeds):
                trials.append(self.trial(kind, seed))
        for seed in range(p.compare_seeds):
            trials.append(self.trial("resnet", seed, split_how="window"))
            trials.append(self.trial("resnet", seed, input_name="fused"))
        for snr in p.snr_levels:
            for seed in range(p.snr_seeds):
                if snr == 10.0 and seed < p.seeds:
                    continue  # already in Table 3
                trials.append(self.trial("resnet", seed, snr=snr))
        self.results["trials"] = trials
        self._inference()
        self.results["seconds"] = time.perf_counter() - t0
        return self.results
