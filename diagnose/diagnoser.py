"""A trained diagnoser in one file: ``torch.save`` of plain dicts, strings and tensors only.

It loads with ``torch.load(path, weights_only=True)`` (no arbitrary unpickling):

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

from replay import FAULTS, JointDiagError
from replay.mcap_write import atomic_output

from .classifier import classifier_from_state
from .preprocess import Preprocessor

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

    classifier: object  # TorchClassifier | SVMClassifier
    preprocess: Preprocessor  # raw windows -> network input (torque residuals, standardisation)
    channels: tuple[str, ...]  # the raw channels the windows are cut from
    input_name: str  # "multi" | "fused" | "custom"
    rate_hz: float
    window: int
    stride: int
    data: dict = field(default_factory=dict)  # training files and their hashes, split, seed
    metrics: dict = field(default_factory=dict)  # validation / test results at training time
    tsne: dict = field(default_factory=dict)  # view -> {"embedding", "reference", "labels", ...} (a later stage)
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
