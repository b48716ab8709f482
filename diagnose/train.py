"""The training loop of the torch models, as the paper trains them.

Adam with L2 regularisation (``weight_decay``), the learning rate decayed by 0.99 every epoch,
batches of 64, early stopping on the validation accuracy (the best epoch's weights are kept).
Seeding is scoped to the call: the global torch random state is left as it was.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from replay import ConfigError

from .cpu import set_torch_threads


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

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size", "patience"):
            value = getattr(self, name)
            if int(value) != value or value < 1:
                raise ConfigError(f"--{name.replace('_', '-')} must be a whole number >= 1, got {value}")
        if not self.lr > 0:
            raise ConfigError(f"--lr must be > 0, got {self.lr}")

    def as_dict(self) -> dict:
        return asdict(self)


def log_loss_and_accuracy(proba: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Mean cross-entropy and accuracy of class probabilities [N, K] against labels [N]."""
    if not len(y):
        return math.nan, math.nan
    y = np.asarray(y)
    loss = float(-np.log(np.clip(proba[np.arange(len(y)), y], 1e-12, 1)).mean())
    return loss, float((proba.argmax(1) == y).mean())


def train_network(net: nn.Module, x: np.ndarray, y: np.ndarray, x_val: np.ndarray | None, y_val: np.ndarray | None,
                  cfg: TrainConfig, predict_proba: Callable[[np.ndarray], np.ndarray], progress: bool = True,
                  desc: str = "train") -> list[dict]:
    """Train ``net`` in place; returns one history row per epoch. Without validation data every epoch runs."""
    set_torch_threads(requested=cfg.threads)
    has_val = x_val is not None and y_val is not None and len(y_val) > 0
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(cfg.seed)
        rng = np.random.default_rng(cfg.seed)
        xt, yt = torch.from_numpy(np.ascontiguousarray(x)), torch.from_numpy(np.asarray(y, np.int64))
        opt = torch.optim.Adam(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        sched = torch.optim.lr_scheduler.ExponentialLR(opt, gamma=cfg.lr_decay)
        loss_fn = nn.CrossEntropyLoss()
        history: list[dict] = []
        best, best_state, since_best = -1.0, None, 0
        t0 = time.perf_counter()
        bar = tqdm(range(cfg.epochs), desc=desc, unit="epoch", disable=not progress or None, leave=False)
        for epoch in bar:
            net.train()
            loss_sum, correct, total = _epoch(net, xt, yt, rng.permutation(len(yt)), cfg.batch_size, opt, loss_fn)
            sched.step()
            train_seconds = time.perf_counter() - t0
            val_loss, val_acc = log_loss_and_accuracy(predict_proba(x_val), y_val) if has_val else (math.nan, math.nan)
            row = {"epoch": epoch + 1, "train_loss": loss_sum / max(1, total), "train_acc": correct / max(1, total),
                   "val_loss": val_loss, "val_acc": val_acc, "seconds": train_seconds,
                   "lr": opt.param_groups[0]["lr"]}
            history.append(row)
            bar.set_postfix(loss=f"{row['train_loss']:.3f}", acc=f"{row['train_acc']:.3f}", val=f"{val_acc:.3f}")
            if has_val:
                if val_acc > best:  # accuracy only: a loss still creeping down would keep training forever
                    best, best_state, since_best = val_acc, copy.deepcopy(net.state_dict()), 0
                else:
                    since_best += 1
                    if since_best >= cfg.patience:
                        break
            t0 += time.perf_counter() - t0 - train_seconds  # validation time does not count as training time
    if best_state is not None:
        net.load_state_dict(best_state)
    net.eval()
    return history


def _epoch(net, xt, yt, order: np.ndarray, batch_size: int, opt, loss_fn) -> tuple[float, int, int]:
    """One pass over the training windows in ``order``: (summed loss, correct, seen)."""
    order = torch.from_numpy(order)
    total, correct, loss_sum = 0, 0, 0.0
    for i in range(0, len(order), batch_size):
        idx = order[i:i + batch_size]
        if len(idx) < 2:  # BatchNorm needs two samples
            continue
        xb, yb = xt[idx], yt[idx]
        logits = net(xb)
        loss = loss_fn(logits, yb)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        loss_sum += float(loss.detach()) * len(idx)
        correct += int((logits.argmax(1) == yb).sum())
        total += len(idx)
    return loss_sum, correct, total
