"""Training a diagnoser from a folder of labelled logs: windows, split, normalise, fit, measure."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from replay import FAULTS, ConfigError
from replay.dataset import DEFAULT_STRIDE, DEFAULT_WINDOW, WindowSet, build_windows, split
from replay.windows import INPUTS

from .checkpoint import Diagnoser
from .classifier import MODEL_KINDS, TrainConfig, make_classifier
from .metrics import evaluate_predictions
from .models import ArchConfig
from .preprocess import Preprocessor


@dataclass
class TrainResult:
    diagnoser: Diagnoser
    windows: WindowSet
    train_idx: np.ndarray
    val_idx: np.ndarray
    test_idx: np.ndarray
    seconds: float


def load_windows(data, input_name: str = "multi", window: int = DEFAULT_WINDOW, stride: int = DEFAULT_STRIDE,
                 rate_hz: float | None = None, cache_dir=None, progress: bool = True, **read_options) -> WindowSet:
    if input_name not in INPUTS:
        raise ConfigError(f"unknown input {input_name!r}; use one of {', '.join(INPUTS)}")
    if window < 8 or stride < 1:
        raise ConfigError(f"window must be >= 8 samples and stride >= 1, got {window} and {stride}")
    return build_windows(data, INPUTS[input_name], window, stride, rate_hz=rate_hz, cache_dir=cache_dir,
                         progress=progress, **read_options)


def fit_on_windows(ws: WindowSet, kind: str, input_name: str, split_how: str = "run", train_cfg: TrainConfig | None = None,
                   arch: ArchConfig | None = None, progress: bool = True, desc: str | None = None) -> TrainResult:
    """Split ``ws``, fit a ``kind`` model on the training part, keep validation and test metrics."""
    if kind not in MODEL_KINDS:
        raise ConfigError(f"unknown model {kind!r}; use one of {', '.join(MODEL_KINDS)}")
    present = np.unique(ws.y)
    if len(present) < 2:
        only = FAULTS[int(present[0])].label if len(present) else "none"
        raise ConfigError(f"the data holds windows of one class only ({only}); a classifier needs at least two")
    train_cfg = train_cfg or TrainConfig()
    tr, va, te = split(ws, split_how, seed=train_cfg.seed)
    if not len(tr) or not len(va):
        raise ConfigError(f"too few runs to split by {split_how}: {len(tr)} training and {len(va)} validation "
                          "windows; simulate more runs per fault")
    pre = Preprocessor.fit(ws.x[tr], ws.y[tr], ws.channels, ws.rate_hz)
    arch = arch or ArchConfig(kind=kind)
    arch.kind, arch.in_channels, arch.length = kind, len(pre.input_channels), ws.length
    clf = make_classifier(kind, arch, train_cfg)
    t0 = time.perf_counter()
    clf.fit(pre(ws.x[tr]), ws.y[tr], pre(ws.x[va]), ws.y[va], progress=progress, desc=desc)
    seconds = time.perf_counter() - t0
    metrics = {"train_seconds": seconds}
    for name, idx in (("train", tr), ("val", va), ("test", te)):
        if len(idx):
            m = evaluate_predictions(ws.y[idx], clf.predict_proba(pre(ws.x[idx])))
            metrics[name] = {"accuracy": m["accuracy"], "windows": m["windows"]}
    train_runs = sorted(set(ws.run[tr].tolist()))
    data = {"files": [Path(ws.files[r]).name for r in train_runs], "hashes": [ws.hashes[r] for r in train_runs],
            "split": split_how, "seed": train_cfg.seed, "windows": {"train": len(tr), "val": len(va), "test": len(te)}}
    diag = Diagnoser(clf, pre, ws.channels, input_name, ws.rate_hz, ws.length, ws.stride, data, metrics)
    return TrainResult(diag, ws, tr, va, te, seconds)
