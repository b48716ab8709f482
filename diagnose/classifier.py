"""One small contract over every model, shaped like a scikit-learn estimator.

``fit(x, y, x_val, y_val) -> self`` (the per-epoch history on ``.history``), ``predict_proba``,
``predict``, ``score`` (accuracy), and ``state`` / ``from_state`` for the checkpoint.
``TorchClassifier`` wraps a network of :mod:`diagnose.models` trained by :mod:`diagnose.train` and
predicts through its inference copy (``models.inference_network``) in its ``precision`` (fp32, or
bf16 on CPUs that have it; kept in the checkpoint, chosen again at load);
``SVMClassifier`` is scikit-learn's RBF SVC on the flattened, standardised windows. Constructors
have no global side effects: seeding and warning filters are scoped to the call that needs them.
"""

from __future__ import annotations

import math
import time
import warnings
from typing import Protocol, runtime_checkable

import numpy as np
import torch

from replay import ConfigError

from .kinds import PRECISIONS
from .models import ArchConfig, build_network, inference_network, precision_context
from .train import TrainConfig, log_loss_and_accuracy, train_network


@runtime_checkable
class Classifier(Protocol):
    """What the diagnoser, the benchmark and the checkpoint need of a model. Windows are [N, C, L]."""

    kind: str
    arch: ArchConfig
    history: list[dict]
    precision: str  # of predictions: "fp32" or "bf16"

    def fit(self, x: np.ndarray, y: np.ndarray, x_val: np.ndarray | None = None, y_val: np.ndarray | None = None,
            progress: bool = True, desc: str | None = None) -> "Classifier": ...

    def predict_proba(self, x: np.ndarray) -> np.ndarray: ...

    def predict(self, x: np.ndarray) -> np.ndarray: ...

    def score(self, x: np.ndarray, y: np.ndarray) -> float: ...

    def state(self) -> tuple[dict, dict[str, torch.Tensor]]: ...


class _Scoring:
    """``predict`` and ``score`` from ``predict_proba``."""

    def predict(self, x: np.ndarray) -> np.ndarray:
        return self.predict_proba(x).argmax(1)

    def score(self, x: np.ndarray, y: np.ndarray) -> float:
        """Accuracy on (x, y); NaN for no windows."""
        return log_loss_and_accuracy(self.predict_proba(x), y)[1]


class TorchClassifier(_Scoring):
    """A network from :mod:`diagnose.models` and the settings it is trained with."""

    def __init__(self, arch: ArchConfig, train: TrainConfig | None = None, precision: str = "fp32"):
        self.arch = arch
        self.train_cfg = train or TrainConfig()
        with torch.random.fork_rng(devices=[]):  # the seed decides the initial weights, nothing else
            torch.manual_seed(self.train_cfg.seed)
            self.net = build_network(arch)
        self.history: list[dict] = []
        self.precision = precision
        self._inference = None  # inference_network(self.net), made on first use after the weights last changed

    @property
    def kind(self) -> str:
        return self.arch.kind

    @property
    def precision(self) -> str:
        return self._precision

    @precision.setter
    def precision(self, value: str) -> None:
        if value not in PRECISIONS:
            raise ConfigError(f"unknown precision {value!r}; use one of {', '.join(PRECISIONS)}")
        self._precision = value

    def fit(self, x, y, x_val=None, y_val=None, progress: bool = True, desc: str | None = None) -> "TorchClassifier":
        self._inference = None
        # Validation runs on the network as trained, so early stopping, and with it the weights, do not
        # depend on the inference path.
        self.history = train_network(self.net, x, y, x_val, y_val, self.train_cfg, self._trained_proba, progress,
                                     desc or f"train {self.kind}")
        self._inference = None
        return self

    @torch.no_grad()
    def _trained_proba(self, x: np.ndarray, batch: int = 512) -> np.ndarray:
        self.net.eval()
        return self._batched(lambda xb: self.net(xb), x, batch)

    def _network(self) -> torch.nn.Module:
        if self._inference is None:
            self._inference = inference_network(self.net)
        return self._inference

    @torch.inference_mode()
    def predict_proba(self, x: np.ndarray, batch: int = 512) -> np.ndarray:
        net = self._network()
        with precision_context(self.precision):
            return self._batched(net, x, batch)

    def _batched(self, net, x: np.ndarray, batch: int) -> np.ndarray:
        out = [torch.softmax(net(torch.from_numpy(np.ascontiguousarray(x[i:i + batch]))).float(), 1).numpy()
               for i in range(0, len(x), batch)]
        return np.concatenate(out) if out else np.zeros((0, self.arch.classes), np.float32)

    @torch.inference_mode()
    def features(self, x: np.ndarray, batch: int = 512,
                 views: tuple[str, ...] | None = None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Probabilities and every named intermediate output (or only those named in ``views``), each
        flattened to [N, D]."""
        net = self._network()
        probs, feats = [], {}
        for i in range(0, len(x), batch):
            with precision_context(self.precision):
                logits, f = net.features(torch.from_numpy(np.ascontiguousarray(x[i:i + batch])))
            probs.append(torch.softmax(logits.float(), 1).numpy())
            for k, v in f.items():
                if views is not None and k not in views:
                    continue  # summarising every block's output cost a batch ~7 % where one view was needed
                # Conv features [B, C, L] are summarised by their per-channel mean and max over time.
                v = torch.cat([v.mean(-1), v.amax(-1)], 1) if v.dim() == 3 else v
                feats.setdefault(k, []).append(v.float().numpy())
        return np.concatenate(probs), {k: np.concatenate(v) for k, v in feats.items()}

    def state(self) -> tuple[dict, dict[str, torch.Tensor]]:
        return ({"arch": self.arch.as_dict(), "train": self.train_cfg.as_dict(), "history": self.history,
                 "precision": self.precision}, {f"net.{k}": v for k, v in self.net.state_dict().items()})

    @classmethod
    def from_state(cls, config: dict, tensors: dict[str, torch.Tensor]) -> "TorchClassifier":
        model = cls(ArchConfig.from_dict(config["arch"]), TrainConfig(**config["train"]),
                    config.get("precision", "fp32"))  # checkpoints from before the setting: fp32
        model.net.load_state_dict({k[4:]: v for k, v in tensors.items() if k.startswith("net.")})
        model.net.eval()
        model.history = config.get("history", [])
        return model


class SVMClassifier(_Scoring):
    """RBF support vector machine on flattened standardised windows (scikit-learn's SVC).

    Fitting is O(n^2) in the windows: at most ``max_train`` of them (a random sample).
    """

    kind = "svm"

    @property
    def precision(self) -> str:
        return "fp32"  # scikit-learn's float64, never lower

    @precision.setter
    def precision(self, value: str) -> None:
        if value != "fp32":
            raise ConfigError(f"precision {value!r} is for the torch models; an svm model runs at full precision")

    def __init__(self, arch: ArchConfig, train: TrainConfig | None = None, C: float = 10.0, max_train: int = 4000):
        from sklearn.svm import SVC

        self.arch, self.train_cfg, self.C, self.max_train = arch, train or TrainConfig(), C, max_train
        self.svc = SVC(kernel="rbf", C=C, gamma="scale", probability=True, random_state=self.train_cfg.seed)
        self.history: list[dict] = []

    def fit(self, x, y, x_val=None, y_val=None, progress: bool = True, desc: str | None = None) -> "SVMClassifier":
        rng = np.random.default_rng(self.train_cfg.seed)
        idx = np.arange(len(y))
        if len(idx) > self.max_train:
            idx = np.sort(rng.choice(idx, self.max_train, replace=False))
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", "The `probability` parameter", FutureWarning)
            self.svc.fit(x[idx].reshape(len(idx), -1), y[idx])
        seconds = time.perf_counter() - t0
        has_val = x_val is not None and y_val is not None
        val_loss, val_acc = log_loss_and_accuracy(self.predict_proba(x_val), y_val) if has_val else (math.nan,) * 2
        self.history = [{"epoch": 1, "train_loss": math.nan, "train_acc": self.score(x[idx], y[idx]),
                         "val_loss": val_loss, "val_acc": val_acc, "seconds": seconds, "lr": math.nan}]
        return self

    def predict_proba(self, x: np.ndarray) -> np.ndarray:
        p = self.svc.predict_proba(x.reshape(len(x), -1))
        out = np.zeros((len(x), self.arch.classes), np.float32)
        out[:, self.svc.classes_] = p  # classes never seen in training keep probability 0
        return out

    def state(self) -> tuple[dict, dict[str, torch.Tensor]]:
        scalars, tensors = {}, {}
        for k, v in vars(self.svc).items():
            if isinstance(v, np.ndarray):
                tensors[f"svc.{k}"] = torch.from_numpy(np.ascontiguousarray(v))
            elif isinstance(v, (bool, int, float, str, type(None))) or (
                    isinstance(v, tuple) and all(isinstance(e, int) for e in v)):
                scalars[k] = list(v) if isinstance(v, tuple) else v
            elif isinstance(v, np.generic):
                scalars[k] = v.item()
        return ({"arch": self.arch.as_dict(), "train": self.train_cfg.as_dict(), "history": self.history,
                 "svc": scalars, "svc_tuples": [k for k, v in vars(self.svc).items() if isinstance(v, tuple)],
                 "C": self.C, "max_train": self.max_train}, tensors)

    @classmethod
    def from_state(cls, config: dict, tensors: dict[str, torch.Tensor]) -> "SVMClassifier":
        model = cls(ArchConfig.from_dict(config["arch"]), TrainConfig(**config["train"]), config["C"],
                    config["max_train"])
        for k, v in config["svc"].items():
            setattr(model.svc, k, tuple(v) if k in config["svc_tuples"] else v)
        for k, v in tensors.items():
            if k.startswith("svc."):
                setattr(model.svc, k[4:], v.numpy())
        model.history = config.get("history", [])
        return model


def make_classifier(kind: str, arch: ArchConfig, train: TrainConfig | None = None) -> Classifier:
    if kind == "svm":
        return SVMClassifier(arch, train)
    return TorchClassifier(arch, train)


def classifier_from_state(config: dict, tensors: dict) -> Classifier:
    kind = config["arch"]["kind"]
    return (SVMClassifier if kind == "svm" else TorchClassifier).from_state(config, tensors)
