"""The diagnoser: a classifier with its preprocessing, fitted from windows and kept in one file.

``fit_on_windows`` splits a window set, fits the preprocessing and a classifier on the training
part and measures it; :class:`Diagnoser` applies it to raw windows and saves it as a checkpoint,
``torch.save`` of plain dicts, strings and tensors only. It loads with ``torch.load(path, weights_only=True)`` (no arbitrary unpickling):

    {"format": "jointdiag-checkpoint", "format_version": 1,
     "meta": "<JSON: model kind, architecture, training settings, per-epoch history, class ids
              and names, input channels, sample rate, window and stride, normalisation,
              the training files' sha256, library versions, the t-SNE reference set's layout>",
     "tensors": {"net.<parameter>": ..., "svc.<attribute>": ..., "tsne.<view>": ...}}
"""

from __future__ import annotations

import json
import platform
import time
from dataclasses import dataclass, field
from importlib.metadata import version
from pathlib import Path

import numpy as np
import torch

from replay import (DEFAULT_STRIDE, DEFAULT_WINDOW, FAULTS, INPUTS, ConfigError, JointDiagError, WindowSet,
                    atomic_output, build_windows, split)

from .classifier import Classifier, classifier_from_state, make_classifier
from .kinds import MODEL_KINDS
from .metrics import evaluate_predictions
from .models import ArchConfig
from .preprocess import Preprocessor
from .train import TrainConfig

FORMAT = "jointdiag-checkpoint"
FORMAT_VERSION = 1


class ModelError(JointDiagError):
    """A checkpoint cannot be used: missing, corrupt, another version, or other window parameters."""


def library_versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for dist in ("jointdiag", "torch", "numpy", "scikit-learn", "mcap", "rerun-sdk", "openTSNE"):
        try:
            out[dist] = version(dist)
        except Exception:  # noqa: BLE001 - an uninstalled optional library is just not listed
            pass
    return out


@dataclass
class Diagnoser:
    """A classifier with everything needed to apply it to new logs."""

    classifier: Classifier
    preprocess: Preprocessor  # raw windows -> network input (torque residuals, standardisation)
    channels: tuple[str, ...]  # the raw channels the windows are cut from
    input_name: str  # "multi" | "fused" | "custom"
    rate_hz: float
    window: int
    stride: int
    data: dict = field(default_factory=dict)  # training files and their hashes, split, seed
    metrics: dict = field(default_factory=dict)  # validation / test results at training time
    tsne: dict = field(default_factory=dict)  # view -> {"embedding", "reference", "labels", ...}: embeddings.py
    created: str = field(default_factory=lambda: time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
    versions: dict = field(default_factory=library_versions)

    @property
    def kind(self) -> str:
        return self.classifier.kind

    @property
    def identity(self) -> str:
        """A short stable id of the trained model (its training files, settings and creation time)."""
        import hashlib

        key = json.dumps([self.kind, self.data.get("hashes", []), self.channels, self.window, self.stride,
                          self.created], sort_keys=True)
        return f"{self.kind}-{hashlib.sha256(key.encode()).hexdigest()[:12]}"

    def predict_proba(self, x_raw: np.ndarray) -> np.ndarray:
        """Class probabilities [N, 10] of raw (not normalised) windows [N, C, L]."""
        return self.classifier.predict_proba(self.preprocess(x_raw))

    def predict(self, x_raw: np.ndarray) -> np.ndarray:
        """Class index (0..9, ``replay.FAULTS[i]``) of raw windows [N, C, L]."""
        return self.predict_proba(x_raw).argmax(1)

    def check_windows(self, window: int | None = None, stride: int | None = None, path=None) -> None:
        for name, mine, asked in (("window", self.window, window), ("stride", self.stride, stride)):
            if asked is not None and asked != mine:
                raise ModelError(f"the model was trained on a {name} of {mine} samples, not {asked}; "
                                 f"use --{name} {mine} or retrain", path)

    def save(self, path: str | Path) -> None:
        config, tensors = self.classifier.state()
        tsne_meta = {}
        for view, d in self.tsne.items():
            tsne_meta[view] = {k: v for k, v in d.items() if not isinstance(v, np.ndarray)}
            for k, v in d.items():
                if isinstance(v, np.ndarray):
                    tensors[f"tsne.{view}.{k}"] = torch.from_numpy(np.ascontiguousarray(v))
        meta = {"model": config, "classes": [{"id": f.id, "name": f.name} for f in FAULTS],
                "channels": list(self.channels), "input": self.input_name, "rate_hz": self.rate_hz,
                "window": self.window, "stride": self.stride, "preprocess": self.preprocess.to_dict(),
                "data": self.data, "metrics": self.metrics, "tsne": tsne_meta, "created": self.created,
                "versions": self.versions}
        path = Path(path)
        if path.parent and not path.parent.exists():
            path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_output(path) as f:
            torch.save({"format": FORMAT, "format_version": FORMAT_VERSION, "meta": json.dumps(meta),
                        "tensors": tensors}, f)

    @classmethod
    def load(cls, path: str | Path) -> "Diagnoser":
        path = Path(path)
        if not path.is_file():
            raise ModelError("no such model file", path)
        try:
            blob = torch.load(path, weights_only=True, map_location="cpu")
        except Exception as err:  # noqa: BLE001 - any unreadable file is reported the same way
            raise ModelError(f"not a readable jointdiag checkpoint ({type(err).__name__})", path) from None
        if not isinstance(blob, dict) or blob.get("format") != FORMAT:
            raise ModelError("not a jointdiag checkpoint", path)
        if blob.get("format_version") != FORMAT_VERSION:
            raise ModelError(f"checkpoint format {blob.get('format_version')} is from another version of "
                             f"jointdiag (this one reads format {FORMAT_VERSION}); retrain the model", path)
        try:
            meta, tensors = json.loads(blob["meta"]), blob["tensors"]
            classifier = classifier_from_state(meta["model"], tensors)
            tsne = {}
            for view, d in meta.get("tsne", {}).items():
                tsne[view] = dict(d)
                prefix = f"tsne.{view}."
                for k, v in tensors.items():
                    if k.startswith(prefix):
                        tsne[view][k[len(prefix):]] = v.numpy()
            return cls(classifier, Preprocessor.from_dict(meta["preprocess"]), tuple(meta["channels"]),
                       meta["input"], float(meta["rate_hz"]), int(meta["window"]), int(meta["stride"]),
                       meta.get("data", {}), meta.get("metrics", {}), tsne, meta.get("created", ""),
                       meta.get("versions", {}))
        except (KeyError, TypeError, ValueError, RuntimeError) as err:
            raise ModelError(f"checkpoint is damaged ({type(err).__name__}: {err})", path) from None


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
    """The windows of labelled logs for one of the model inputs (``multi`` or ``fused``)."""
    if input_name not in INPUTS:
        raise ConfigError(f"unknown input {input_name!r}; use one of {', '.join(INPUTS)}")
    if window < 8 or stride < 1:
        raise ConfigError(f"window must be >= 8 samples and stride >= 1, got {window} and {stride}")
    return build_windows(data, INPUTS[input_name], window, stride, rate_hz=rate_hz, cache_dir=cache_dir,
                         progress=progress, **read_options)


def fit_on_windows(ws: WindowSet, kind: str, input_name: str, split_how: str = "run",
                   train_cfg: TrainConfig | None = None, arch: ArchConfig | None = None, progress: bool = True,
                   desc: str | None = None) -> TrainResult:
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
