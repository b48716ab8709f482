"""``jointdiag bench``: the paper's comparison (Tables 3 and 4) reproduced on our simulated data.

Every model is trained on runs simulated with one seed and tested on runs simulated with
another, never seen in training. Written to ``--out``: ``bench.md`` (the tables), one CSV per
table, ``curves.png`` (validation accuracy per epoch, as the paper's Fig. 5), ``snr.png``
(accuracy against SNR) and ``bench.json`` (every number).
"""

from __future__ import annotations

import json
import math
import statistics
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import torch

from replay import FAULTS
from replay.dataset_sim import simulate_folder
from replay.simulate import SimulationConfig

from .classifier import MODEL_KINDS, PAPER_NAMES, TrainConfig
from .metrics import evaluate_predictions
from .models import ArchConfig, build_network, flops_per_window
from .train import fit_on_windows, load_windows

PAPER_TABLE_3 = {"resnet": 99.87, "lstm": 98.67, "cnn": 95.73, "mlp": 68.16, "svm": 63.02}  # test accuracy, %
TARGET = 0.99  # validation accuracy for "time to accuracy"


@dataclass
class BenchPlan:
    runs_per_fault: int = 20  # training pool (split 7:2:1 by run)
    test_runs_per_fault: int = 6  # other seed, never trained on
    duration_s: float = 40.0
    window: int = 216
    stride: int = 76  # 14 training runs a class x 50 windows = 7,000 training windows, the paper's size
    seeds: int = 5  # Table 3 and 4
    compare_seeds: int = 2  # split by window, fused input
    epochs: int = 40
    lstm_epochs: int = 20  # the LSTM costs ~13 s an epoch here; capped so the bench ends within the hour
    patience: int = 5
    models: tuple[str, ...] = MODEL_KINDS
    snr_levels: tuple[float, ...] = (-5.0, 0.0, 5.0, 10.0, 15.0, 20.0)
    snr_seeds: int = 1
    train_seed: int = 0
    test_seed: int = 1_000_000


QUICK = BenchPlan(runs_per_fault=4, test_runs_per_fault=2, duration_s=12.0, stride=58, seeds=2, compare_seeds=1, epochs=3,
                  lstm_epochs=3,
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


def _mean_std(values) -> tuple[float, float]:
    values = [v for v in values if v is not None and not math.isnan(v)]
    if not values:
        return math.nan, math.nan
    return statistics.fmean(values), (statistics.stdev(values) if len(values) > 1 else 0.0)


def _fmt(mean: float, std: float, pct: bool = True) -> str:
    if math.isnan(mean):
        return "-"
    k = 100 if pct else 1
    return f"{k * mean:.2f} ± {k * std:.2f}"


def matmul_gflops(n: int = 1024, reps: int = 20) -> float:
    a, b = torch.randn(n, n), torch.randn(n, n)
    a @ b
    t0 = time.perf_counter()
    for _ in range(reps):
        a @ b
    return 2 * n**3 * reps / (time.perf_counter() - t0) / 1e9


def inference_speed(kind: str, in_channels: int, length: int, batch: int = 256, reps: int = 10) -> dict:
    cfg = ArchConfig(kind=kind, in_channels=in_channels, length=length)
    net = build_network(cfg).eval()
    x = torch.randn(batch, in_channels, length)
    with torch.no_grad():
        net(x)
        t0 = time.perf_counter()
        for _ in range(reps):
            net(x)
        dt = (time.perf_counter() - t0) / reps
    flops = flops_per_window(net, cfg)
    return {"model": kind, "windows_per_s": batch / dt, "mflop_per_window": flops / 1e6,
            "gflop_per_s": flops * batch / dt / 1e9}


class Bench:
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
                                         stride or self.plan.stride, cache_dir=self.out / "cache",
                                         progress=self.progress)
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
        cfg = TrainConfig(epochs=p.lstm_epochs if kind == "lstm" else p.epochs, patience=p.patience, seed=seed)
        res = fit_on_windows(train, kind, input_name, split_how, cfg, progress=self.progress,
                             desc=f"{kind} seed {seed} {input_name}/{split_how} {snr:g} dB")
        diag = res.diagnoser
        hist = diag.classifier.history
        test_acc = evaluate_predictions(test.y, diag.predict_proba(test.x))["accuracy"]
        row = {"model": kind, "seed": seed, "input": input_name, "split": split_how, "snr_db": snr,
               "train_acc": diag.metrics["train"]["accuracy"], "val_acc": diag.metrics["val"]["accuracy"],
               "test_acc": test_acc, "train_windows": len(res.train_idx), "test_windows": len(test),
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
        in_ch = len(self.windows("train", 10.0, "multi").channels) + 2  # + the two torque residuals
        self.results["inference"] = {"matmul_gflop_per_s": matmul_gflops(),
                                     "models": [inference_speed(k, in_ch, self.plan.window)
                                                for k in self.plan.models if k != "svm"]}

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

    # -- reporting -------------------------------------------------------------------------
    def write(self) -> Path:
        r = self.results
        trials = r["trials"]
        self.out.mkdir(parents=True, exist_ok=True)

        def pick(**kw):
            return [t for t in trials if all(t[k] == v for k, v in kw.items())]

        t3, t4 = [], []
        cnn_time = _mean_std([t["train_seconds"] for t in pick(model="cnn", input="multi", split="run", snr_db=10.0)])[0]
        for kind in self.plan.models:
            rows = pick(model=kind, input="multi", split="run", snr_db=10.0)
            if not rows:
                continue
            tr, te = _mean_std([t["train_acc"] for t in rows]), _mean_std([t["test_acc"] for t in rows])
            t3.append({"model": PAPER_NAMES[kind], "train_acc": _fmt(*tr), "test_acc": _fmt(*te),
                       "paper_test_acc": f"{PAPER_TABLE_3[kind]:.2f}", "seeds": len(rows),
                       "train_mean": tr[0], "test_mean": te[0], "test_std": te[1]})
            secs = _mean_std([t["train_seconds"] for t in rows])
            ttt = [t["time_to_99_s"] for t in rows]
            t4.append({"model": PAPER_NAMES[kind], "best_val_acc": _fmt(*_mean_std([t["best_val_acc"] for t in rows])),
                       "stable_epoch": _fmt(*_mean_std([t["stable_epoch"] for t in rows]), pct=False),
                       "train_s": _fmt(*secs, pct=False),
                       "time_vs_cnn": f"{secs[0] / cnn_time:.2f} T" if cnn_time and not math.isnan(cnn_time) else "-",
                       "time_to_99_s": (_fmt(*_mean_std(ttt), pct=False) if any(v is not None for v in ttt) else "never")
                       + f" ({sum(v is not None for v in ttt)}/{len(ttt)} seeds)"})
        splits = []
        for how in ("run", "window"):
            rows = pick(model="resnet", input="multi", split=how, snr_db=10.0)
            splits.append({"split": how, "in_split_val_acc": _fmt(*_mean_std([t["val_acc"] for t in rows])),
                           "unseen_runs_test_acc": _fmt(*_mean_std([t["test_acc"] for t in rows])), "seeds": len(rows)})
        inputs = []
        for name in ("multi", "fused"):
            rows = pick(model="resnet", input=name, split="run", snr_db=10.0)
            inputs.append({"input": name, "test_acc": _fmt(*_mean_std([t["test_acc"] for t in rows])), "seeds": len(rows)})
        snr = []
        for level in self.plan.snr_levels:
            rows = pick(model="resnet", input="multi", split="run", snr_db=level)
            m, s = _mean_std([t["test_acc"] for t in rows])
            snr.append({"snr_db": level, "test_acc": _fmt(m, s), "mean": m, "seeds": len(rows)})
        inf = r["inference"]

        def table(rows, cols, heads):
            lines = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
            lines += ["| " + " | ".join(str(row[c]) for c in cols) + " |" for row in rows]
            return "\n".join(lines)

        for name, rows in (("table3", t3), ("table4", t4), ("splits", splits), ("inputs", inputs), ("snr", snr),
                           ("inference", inf["models"])):
            import csv

            with open(self.out / f"{name}.csv", "w", newline="") as f:
                w = csv.DictWriter(f, fieldnames=list(rows[0]))
                w.writeheader()
                w.writerows(rows)
        p = self.plan
        md = [f"# jointdiag bench{' --quick' if p == QUICK else ''}", "",
              f"Training pool: {p.runs_per_fault} runs a class × {p.duration_s:g} s (seed {p.train_seed}), split 7:2:1 "
              f"by run, windows of {p.window} every {p.stride} samples; test: {p.test_runs_per_fault} runs a class "
              f"simulated with seed {p.test_seed}+ (never trained on), windows every 29 samples. "
              f"{p.seeds} training seeds; at most {p.epochs} epochs ({p.lstm_epochs} for the LSTM), early stopping "
              f"after {p.patience} without a better validation accuracy. "
              f"Total {r['seconds'] / 60:.1f} min{' of training' if r.get('partial') else ''}.", "",
              "## Table 3: accuracy (%), mean ± std over seeds, SNR 10 dB, multi-channel input", "",
              *(["**Partial**: tables from the trials finished before the bench was stopped "
               "(`jointdiag bench --report`).", ""] if r.get("partial") else []),
              table(t3, ["model", "train_acc", "test_acc", "paper_test_acc", "seeds"],
                    ["model", "train", "test (unseen runs)", "paper's test", "seeds"]), "",
              "## Table 4: convergence and cost", "",
              table(t4, ["model", "best_val_acc", "stable_epoch", "train_s", "time_vs_cnn", "time_to_99_s"],
                    ["model", "best validation acc. (%)", "epochs until stable", "training time (s)",
                     "time relative to CNN", f"time to {100 * TARGET:g} % validation (s)"]), "",
              "## Split by run against the paper's split by window (ResNet)", "",
              table(splits, ["split", "in_split_val_acc", "unseen_runs_test_acc", "seeds"],
                    ["split", "validation acc. (%)", "test on unseen runs (%)", "seeds"]), "",
              "## Multi-channel against the paper's fused channel (ResNet)", "",
              table(inputs, ["input", "test_acc", "seeds"], ["input", "test acc. (%)", "seeds"]), "",
              "## Accuracy against SNR (ResNet, trained and tested at each level)", "",
              table(snr, ["snr_db", "test_acc", "seeds"], ["SNR (dB)", "test acc. (%)", "seeds"]), "",
              f"## Inference at batch 256 (fp32, {torch.get_num_threads()} threads; matmul "
              f"{inf['matmul_gflop_per_s']:.0f} GFLOP/s)", "",
              table([{**m, "windows_per_s": f"{m['windows_per_s']:,.0f}", "mflop_per_window": f"{m['mflop_per_window']:.2f}",
                      "gflop_per_s": f"{m['gflop_per_s']:.1f}", "model": PAPER_NAMES[m["model"]]} for m in inf["models"]],
                    ["model", "windows_per_s", "mflop_per_window", "gflop_per_s"],
                    ["model", "windows/s", "MFLOP/window", "achieved GFLOP/s"]), ""]
        (self.out / "bench.md").write_text("\n".join(md))
        (self.out / "bench.json").write_text(json.dumps(r, indent=1, default=float))
        self._plots(t3, snr)
        return self.out / "bench.md"

    def _plots(self, t3, snr) -> None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 4))
        for kind in self.plan.models:
            rows = [t for t in self.results["trials"] if t["model"] == kind and t["input"] == "multi"
                    and t["split"] == "run" and t["snr_db"] == 10.0]
            if rows and kind != "svm":
                h = rows[0]["history"]
                ax.plot([x["epoch"] for x in h], [100 * x["val_acc"] for x in h], marker=".", label=PAPER_NAMES[kind])
        ax.set_xlabel("epoch")
        ax.set_ylabel("validation accuracy (%)")
        ax.set_title("Training curves (seed 0, SNR 10 dB)")
        ax.grid(alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(self.out / "curves.png", dpi=110)
        plt.close(fig)
        fig, ax = plt.subplots(figsize=(6, 3.5))
        ax.plot([s["snr_db"] for s in snr], [100 * s["mean"] for s in snr], marker="o")
        ax.set_xlabel("SNR (dB)")
        ax.set_ylabel("ResNet test accuracy (%)")
        ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(self.out / "snr.png", dpi=110)
        plt.close(fig)


def run_bench(out: str | Path, quick: bool = False, progress: bool = True, report: bool = False) -> Path:
    bench = Bench(Path(out), QUICK if quick else BenchPlan(), progress)
    bench.report_only() if report else bench.run()
    return bench.write()
