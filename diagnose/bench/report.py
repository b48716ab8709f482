"""The bench's report: Tables 3 and 4 and the comparisons as Markdown, CSV and PNG, from the trials."""

from __future__ import annotations

import csv
import json
import math
import statistics
from pathlib import Path

import torch

from ..kinds import PAPER_NAMES
from .trials import QUICK, TARGET, BenchPlan

PAPER_TABLE_3 = {"resnet": 99.87, "lstm": 98.67, "cnn": 95.73, "mlp": 68.16, "svm": 63.02}  # test accuracy, %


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


def _pick(trials: list[dict], **kw) -> list[dict]:
    return [t for t in trials if all(t[k] == v for k, v in kw.items())]


def _main_rows(trials: list[dict], kind: str) -> list[dict]:
    """The Table 3 / 4 trials of one model: multi-channel input, split by run, 10 dB."""
    return _pick(trials, model=kind, input="multi", split="run", snr_db=10.0)


def table3_rows(trials: list[dict], plan: BenchPlan) -> list[dict]:
    rows = []
    for kind in plan.models:
        ts = _main_rows(trials, kind)
        if ts:
            tr, te = _mean_std([t["train_acc"] for t in ts]), _mean_std([t["test_acc"] for t in ts])
            rows.append({"model": PAPER_NAMES[kind], "train_acc": _fmt(*tr), "test_acc": _fmt(*te),
                         "paper_test_acc": f"{PAPER_TABLE_3[kind]:.2f}", "seeds": len(ts),
                         "train_mean": tr[0], "test_mean": te[0], "test_std": te[1]})
    return rows


def table4_rows(trials: list[dict], plan: BenchPlan) -> list[dict]:
    cnn_time = _mean_std([t["train_seconds"] for t in _main_rows(trials, "cnn")])[0]
    rows = []
    for kind in plan.models:
        ts = _main_rows(trials, kind)
        if not ts:
            continue
        secs = _mean_std([t["train_seconds"] for t in ts])
        ttt = [t["time_to_99_s"] for t in ts]
        rows.append({"model": PAPER_NAMES[kind], "best_val_acc": _fmt(*_mean_std([t["best_val_acc"] for t in ts])),
                     "stable_epoch": _fmt(*_mean_std([t["stable_epoch"] for t in ts]), pct=False),
                     "train_s": _fmt(*secs, pct=False),
                     "time_vs_cnn": f"{secs[0] / cnn_time:.2f} T" if cnn_time and not math.isnan(cnn_time) else "-",
                     "time_to_99_s": (_fmt(*_mean_std(ttt), pct=False) if any(v is not None for v in ttt) else "never")
                     + f" ({sum(v is not None for v in ttt)}/{len(ttt)} seeds)"})
    return rows


def comparison_rows(trials: list[dict], plan: BenchPlan) -> tuple[list[dict], list[dict], list[dict]]:
    """Split by run against by window, multi against fused input, accuracy against SNR (all ResNet)."""
    splits, inputs, snr = [], [], []
    for how in ("run", "window"):
        ts = _pick(trials, model="resnet", input="multi", split=how, snr_db=10.0)
        splits.append({"split": how, "in_split_val_acc": _fmt(*_mean_std([t["val_acc"] for t in ts])),
                       "unseen_runs_test_acc": _fmt(*_mean_std([t["test_acc"] for t in ts])), "seeds": len(ts)})
    for name in ("multi", "fused"):
        ts = _pick(trials, model="resnet", input=name, split="run", snr_db=10.0)
        inputs.append({"input": name, "test_acc": _fmt(*_mean_std([t["test_acc"] for t in ts])), "seeds": len(ts)})
    for level in plan.snr_levels:
        ts = _pick(trials, model="resnet", input="multi", split="run", snr_db=level)
        m, s = _mean_std([t["test_acc"] for t in ts])
        snr.append({"snr_db": level, "test_acc": _fmt(m, s), "mean": m, "seeds": len(ts)})
    return splits, inputs, snr


def _table(rows, cols, heads) -> str:
    lines = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    lines += ["| " + " | ".join(str(row[c]) for c in cols) + " |" for row in rows]
    return "\n".join(lines)


def _write_csv(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def write_report(out: Path, plan: BenchPlan, r: dict) -> Path:
    """bench.md, one CSV per table, bench.json and the plots, from ``r`` (the trials' results)."""
    out.mkdir(parents=True, exist_ok=True)
    trials = r["trials"]
    t3, t4 = table3_rows(trials, plan), table4_rows(trials, plan)
    splits, inputs, snr = comparison_rows(trials, plan)
    inf = r["inference"]
    for name, rows in (("table3", t3), ("table4", t4), ("splits", splits), ("inputs", inputs), ("snr", snr),
                       ("inference", inf["models"])):
        _write_csv(out / f"{name}.csv", rows)
    p = plan
    md = [f"# jointdiag bench{' --quick' if p == QUICK else ''}", "",
          f"Training pool: {p.runs_per_fault} runs a class × {p.duration_s:g} s (seed {p.train_seed}), split 7:2:1 "
          f"by run, windows of {p.window} every {p.stride} samples; test: {p.test_runs_per_fault} runs a class "
          f"simulated with seed {p.test_seed}+ (never trained on), windows every 29 samples. "
          f"{p.seeds} training seeds; at most {p.epochs} epochs for every model, early stopping "
          f"after {p.patience} without a better validation accuracy. "
          f"Total {r['seconds'] / 60:.1f} min{' of training' if r.get('partial') else ''}.", "",
          "## Table 3: accuracy (%), mean ± std over seeds, SNR 10 dB, multi-channel input", "",
          *(["**Partial**: tables from the trials finished before the bench was stopped "
             "(`jointdiag bench --report`).", ""] if r.get("partial") else []),
          _table(t3, ["model", "train_acc", "test_acc", "paper_test_acc", "seeds"],
                 ["model", "train", "test (unseen runs)", "paper's test", "seeds"]), "",
          "## Table 4: convergence and cost", "",
          _table(t4, ["model", "best_val_acc", "stable_epoch", "train_s", "time_vs_cnn", "time_to_99_s"],
                 ["model", "best validation acc. (%)", "epochs until stable", "training time (s)",
                  "time relative to CNN", f"time to {100 * TARGET:g} % validation (s)"]), "",
          "## Split by run against the paper's split by window (ResNet)", "",
          _table(splits, ["split", "in_split_val_acc", "unseen_runs_test_acc", "seeds"],
                 ["split", "validation acc. (%)", "test on unseen runs (%)", "seeds"]), "",
          "## Multi-channel against the paper's fused channel (ResNet)", "",
          _table(inputs, ["input", "test_acc", "seeds"], ["input", "test acc. (%)", "seeds"]), "",
          "## Accuracy against SNR (ResNet, trained and tested at each level)", "",
          _table(snr, ["snr_db", "test_acc", "seeds"], ["SNR (dB)", "test acc. (%)", "seeds"]), "",
          f"## Inference at batch 256 ({torch.get_num_threads()} threads; fp32 matmul "
          f"{inf['matmul_gflop_per_s']:.0f} GFLOP/s)", "",
          _table([{**m, "windows_per_s": f"{m['windows_per_s']:,.0f}", "mflop_per_window": f"{m['mflop_per_window']:.2f}",
                   "gflop_per_s": f"{m['gflop_per_s']:.1f}", "model": PAPER_NAMES[m["model"]],
                   "of_matmul": f"{100 * m['of_matmul']:.0f} %"} for m in inf["models"]],
                 ["model", "path", "precision", "windows_per_s", "mflop_per_window", "gflop_per_s", "of_matmul"],
                 ["model", "path", "precision", "windows/s", "MFLOP/window", "achieved GFLOP/s",
                  "of the fp32 matmul"]), ""]
    (out / "bench.md").write_text("\n".join(md))
    (out / "bench.json").write_text(json.dumps(r, indent=1, default=float))
    _plots(out, plan, trials, snr)
    return out / "bench.md"


def _plots(out: Path, plan: BenchPlan, trials: list[dict], snr: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for kind in plan.models:
        rows = [t for t in trials if t["model"] == kind and t["input"] == "multi"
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
    fig.savefig(out / "curves.png", dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot([s["snr_db"] for s in snr], [100 * s["mean"] for s in snr], marker="o")
    ax.set_xlabel("SNR (dB)")
    ax.set_ylabel("ResNet test accuracy (%)")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "snr.png", dpi=110)
    plt.close(fig)
