"""One small interface over every model: ``fit`` / ``predict_proba`` / ``state`` / ``from_state``.

``TorchClassifier`` trains a network as the paper does: Adam with L2 regularisation
(``weight_decay``), the learning rate decayed by 0.99 every epoch, batches of 64, early
stopping on the validation split (the best epoch's weights are kept). ``SVMClassifier`` is
scikit-learn's RBF SVC on the flattened, standardised windows.
"""

from __future__ import annotations

import copy
import math
import os
import time
import warnings
from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from .models import ArchConfig, build_network


@dataclass
class TrainConfig:
    epochs: int = 40
    batch_size: int = 64
    lr: float = 1e-3
    lr_decay: float = 0.99  # per epoch, as the paper
    weight_decay: float = 1e-4  # L2
    patience: int = 6  # epochs without a better validation accuracy before stopping
    seed: int = 0
    threads: int = 0  # 0: every core of the machine

    def as_dict(self) -> dict:
        return asdict(self)


def _threads(n: int) -> int:
    return n or len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (n or os.cpu_count() or 1)


class TorchClassifier:
    """A network from :mod:`diagnose.models` with its training loop."""

    def __init__(self, arch: ArchConfig, train: TrainConfig | None = None):
        self.arch = arch
        self.train_cfg = train or TrainConfig()
        torch.manual_seed(self.train_cfg.seed)
        self.net = build_network(arch)
        self.history: list[dict] = []

    @property
    def kind(self) -> str:
        return self.arch.kind

    def fit(self, x: np.ndarray, y: np.ndarray, x_val: np.ndarray, y_val: np.ndarray, progress: bool = True,
            desc: str | None = None) -> list[dict]:
        cfg = self.train_cfg
        torch.set_num_threads(_threads(cfg.threads))
        torch.manual_seed(cfg.seed)
        rng = np.random.default_rng(cfg.seed)
        xt, yt = torch.from_numpy(np.ascontiguousarray(x)), torch.from_numpy(np.asarray(y, np.int64))
        opt = torch.optim.Adam(self.net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        sched = torch.optim.lr_scheduler.ExponentialLR(opt, gamma=cfg.lr_decay)
        loss_fn = nn.CrossEntropyLoss()
        best, best_state, since_best = -1.0, None, 0
        t0 = time.perf_counter()
        bar = tqdm(range(cfg.epochs), desc=desc or f"train {self.kind}", unit="epoch",
                   disable=not progress or None, leave=False)
        for epoch in bar:
            self.net.train()
            order = torch.from_numpy(rng.permutation(len(yt)))
            total, correct, loss_sum = 0, 0, 0.0
            for i in range(0, len(order), cfg.batch_size):
                idx = order[i:i + cfg.batch_size]
                if len(idx) < 2:  # BatchNorm needs two samples
                    continue
                xb, yb = xt[idx], yt[idx]
                logits = self.net(xb)
                loss = loss_fn(logits, yb)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                loss_sum += float(loss.detach()) * len(idx)
                correct += int((logits.argmax(1) == yb).sum())
                total += len(idx)
            sched.step()
            train_seconds = time.perf_counter() - t0
            val_loss, val_acc = self.score(x_val, y_val)
            row = {"epoch": epoch + 1, "train_loss": loss_sum / max(1, total), "train_acc": correct / max(1, total),
                   "val_loss": val_loss, "val_acc": val_acc, "seconds": train_seconds,
                   "lr": opt.param_groups[0]["lr"]}
            self.history.append(row)
            bar.set_postfix(loss=f"{row['train_loss']:.3f}", acc=f"{row['train_acc']:.3f}", val=f"{val_acc:.3f}")
            if val_acc > best:  # accuracy only: a loss still creeping down would keep training forever
                best, best_state, since_best = val_acc, copy.deepcopy(self.net.state_dict()), 0
            else:
                since_best += 1
                if since_best >= cfg.patience:
                    break
            t0 += time.perf_counter() - t0 - train_seconds  # validation time does not count as training time
        if best_state is not None:
            self.net.load_state_dict(best_state)
        self.net.eval()
        return self.history

    def score(self, x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
        if not len(y):
            return math.nan, math.nan
        p = self.predict_proba(x)
        y = np.asarray(y)
        loss = float(-np.log(np.clip(p[np.arange(len(y)), y], 1e-12, 1)).mean())
        return loss, float((p.argmax(1) == y).mean())

    @torch.no_grad()
    def predict_proba(self, x: np.ndarray, batch: int = 512) -> np.ndarray:
        self.net.eval()
        out = [torch.softmax(self.net(torch.from_numpy(np.ascontiguousarray(x[i:i + batch]))), 1).numpy()
               for i in range(0, len(x), batch)]
        return np.concatenate(out) if out else np.zeros((0, self.arch.classes), np.float32)

    @torch.no_grad()
    def features(self, x: np.ndarray, batch: int = 512) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Probabilities and every named intermediate output, each flattened to [N, D]."""
        self.net.eval()
        probs, feats = [], {}
        for i in range(0, len(x), batch):
            logits, f = self.net.features(torch.from_numpy(np.ascontiguousarray(x[i:i + batch])))
            probs.append(torch.softmax(logits, 1).numpy())
            for k, v in f.items():
                # Conv features [B, C, L] are summarised by their per-channel mean and max over time.
                v = torch.cat([v.mean(-1), v.amax(-1)], 1) if v.dim() == 3 else v
                feats.setdefault(k, []).append(v.numpy())
        return np.concatenate(probs), {k: np.concatenate(v) for k, v in feats.items()}

    def state(self) -> tuple[dict, dict[str, torch.Tensor]]:
        return ({"arch": self.arch.as_dict(), "train": self.train_cfg.as_dict(), "history": self.history},
                {f"net.{k}": v for k, v in self.net.state_dict().items()})

    @classmethod
    def from_state(cls, config: dict, tensors: dict[str, torch.Tensor]) -> "TorchClassifier":
        model = cls(ArchConfig.from_dict(config["arch"]), TrainConfig(**config["train"]))
        model.net.load_state_dict({k[4:]: v for k, v in tensors.items() if k.startswith("net.")})
        model.net.eval()
        model.history = config.get("history", [])
        return model


class SVMClassifier:
    """RBF support vector machine on flattened standardised windows (scikit-learn's SVC).

    Fitting is O(n^2) in the windows: at most ``max_train`` of them (a class-balanced sample).
    """

    kind = "svm"

    def __init__(self, arch: ArchConfig, train: TrainConfig | None = None, C: float = 10.0, max_train: int = 4000):
        from sklearn.svm import SVC

        self.arch, self.train_cfg, self.C, self.max_train = arch, train or TrainConfig(), C, max_train
        warnings.filterwarnings("ignore", "The `probability` parameter", FutureWarning)
        self.svc = SVC(kernel="rbf", C=C, gamma="scale", probability=True, random_state=self.train_cfg.seed)
        self.history: list[dict] = []

    def fit(self, x, y, x_val, y_val, progress: bool = True, desc: str | None = None) -> list[dict]:
        rng = np.random.default_rng(self.train_cfg.seed)
        idx = np.arange(len(y))
        if len(idx) > self.max_train:
            idx = np.sort(rng.choice(idx, self.max_train, replace=False))
        t0 = time.perf_counter()
        with warnings.catch_warnings():  # probability= is deprecated in 1.9, still there until 1.11
            warnings.simplefilter("ignore", FutureWarning)
            self.svc.fit(x[idx].reshape(len(idx), -1), y[idx])
        seconds = time.perf_counter() - t0
        _, train_acc = self.score(x[idx], y[idx])
        val_loss, val_acc = self.score(x_val, y_val)
        self.history = [{"epoch": 1, "train_loss": math.nan, "train_acc": train_acc, "val_loss": val_loss,
                         "val_acc": val_acc, "seconds": seconds, "lr": math.nan}]
        return self.history

    score = TorchClassifier.score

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


MODEL_KINDS = ("resnet", "cnn", "lstm", "mlp", "svm")
PAPER_NAMES = {"svm": "SVM", "mlp": "ANN", "cnn": "CNN", "lstm": "LSTM", "resnet": "ResNet"}


def make_classifier(kind: str, arch: ArchConfig, train: TrainConfig | None = None):
    if kind == "svm":
        return SVMClassifier(arch, train)
    return TorchClassifier(arch, train)


def classifier_from_state(config: dict, tensors: dict):
    kind = config["arch"]["kind"]
    return (SVMClassifier if kind == "svm" else TorchClassifier).from_state(config, tensors)
