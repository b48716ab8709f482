"""Data sets of windows from a folder of logs: decode once (cached), split by run or by window."""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .errors import ConfigError, LogError
from .faults import N_CLASSES, NORMAL_CLASS, class_of
from .files import atomic_output, file_hash, find_logs
from .joint_log import read_arm_logs
from .version import __version__
from .windows import require_signals, resample, window_log

DEFAULT_WINDOW = 216  # the paper's ~216 samples a window
DEFAULT_STRIDE = 29  # the paper's sliding step
DEFAULT_SPLIT = (0.7, 0.2, 0.1)
CACHE_ENV = "JOINTDIAG_CACHE"


def default_cache_dir() -> Path:
    return Path(os.environ.get(CACHE_ENV) or Path.home() / ".cache" / "jointdiag")


@dataclass
class WindowSet:
    """Windows of many logs. Arrays have one entry per window; ``run`` indexes ``files``.

    A run is one arm of one log: a log with several arms (``joint_topic``) gives a run per arm,
    its file repeated in ``files`` and the arm's topic in ``topics``."""

    x: np.ndarray  # float32 [N, C, L], not normalised
    y: np.ndarray  # int64 [N], class at the window's end
    run: np.ndarray  # int64 [N]
    joint: np.ndarray  # int64 [N], column in the run's joint list
    straddle: np.ndarray  # bool [N]
    end_s: np.ndarray  # float64 [N]
    files: list[str]
    hashes: list[str]
    run_class: np.ndarray  # int64 [runs]: the class that run is about (its fault, or normal)
    channels: tuple[str, ...]
    rate_hz: float
    length: int
    stride: int
    joints: list[list[str]] = field(default_factory=list)
    topics: list[str] = field(default_factory=list)  # per run: the arm's JointState topic
    run_arm: np.ndarray | None = None  # int64 [runs]: which robot (arm) each run is of, indexing ``arms``
    arms: list[str] = field(default_factory=list)
    run_source_step: np.ndarray | None = None  # int64 [runs]: each run's Resampled.source_step (None: all 1)

    def __len__(self) -> int:
        return len(self.y)

    @property
    def source_steps(self) -> np.ndarray:
        """int64 [N]: grid samples per sample of each window's log (``Resampled.source_step``)."""
        return np.ones(len(self.y), np.int64) if self.run_source_step is None else self.run_source_step[self.run]

    def subset(self, idx: np.ndarray) -> "WindowSet":
        return WindowSet(self.x[idx], self.y[idx], self.run[idx], self.joint[idx], self.straddle[idx],
                         self.end_s[idx], self.files, self.hashes, self.run_class, self.channels, self.rate_hz,
                         self.length, self.stride, self.joints, self.topics, self.run_arm, self.arms,
                         self.run_source_step)

    def class_counts(self) -> np.ndarray:
        return np.bincount(self.y, minlength=N_CLASSES)


def build_windows(inputs, channels, length: int = DEFAULT_WINDOW, stride: int = DEFAULT_STRIDE,
                  rate_hz: float | None = None, cache_dir: str | Path | None = None, keep_straddling: bool = False,
                  progress: bool = True, **read_options) -> WindowSet:
    """Windows of every labelled log in ``inputs``; cached on disk by content and parameters.

    Windows with unknown labels, touching a gap, or (unless ``keep_straddling``) straddling a
    fault onset are left out: their class is ambiguous.
    """
    files = find_logs(inputs)
    if not files:
        raise LogError("holds no .mcap logs", Path(inputs if isinstance(inputs, (str, Path)) else inputs[0]))
    hashes = [file_hash(f) for f in files]
    key = json.dumps({"v": __version__, "files": hashes, "channels": list(channels), "length": length,
                      "stride": stride, "rate": rate_hz, "straddle": keep_straddling,
                      "read": {k: str(v) for k, v in sorted(read_options.items())}}, sort_keys=True)
    cache = None
    if cache_dir is not False:
        cache = Path(cache_dir or default_cache_dir()) / f"windows-{hashlib.sha256(key.encode()).hexdigest()[:24]}.npz"
        if cache.exists():
            try:
                with np.load(cache, allow_pickle=False) as z:
                    meta = json.loads(str(z["meta"]))
                    idx = meta["run_file"]
                    return WindowSet(z["x"], z["y"], z["run"], z["joint"], z["straddle"], z["end_s"],
                                     [str(files[i]) for i in idx], [hashes[i] for i in idx], z["run_class"],
                                     tuple(channels), float(z["rate_hz"]), length, stride, meta["joints"],
                                     meta["topics"], run_source_step=np.asarray(meta["source_steps"], np.int64))
            except (OSError, ValueError, KeyError):
                pass  # a damaged cache file is rebuilt
    parts, run_class, joints, topics, run_file, steps, rate = [], [], [], [], [], [], rate_hz
    for i, f in enumerate(tqdm(files, desc="windows", unit="log", disable=not progress or None, leave=False)):
        for log in read_arm_logs(f, **read_options):
            require_signals(log, channels)
            res = resample(log, rate)
            rate = rate or res.rate_hz
            w = window_log(res, channels, length, stride, f)
            keep = w.usable & (w.labels >= 0) & (keep_straddling | ~w.straddle)
            jj, ww = np.nonzero(keep)
            r = len(run_file)
            parts.append((w.x[jj, ww], w.labels[jj, ww], np.full(len(jj), r), jj, w.straddle[jj, ww], w.end_s[ww]))
            run_class.append(run_class_of(log.run.get("fault_id"), w.labels))
            joints.append(list(log.names))
            topics.append(log.topic)
            run_file.append(i)
            steps.append(res.source_step)
    cat = [np.concatenate([p[i] for p in parts]) for i in range(6)]
    ws = WindowSet(cat[0].astype(np.float32), cat[1].astype(np.int64), cat[2].astype(np.int64),
                   cat[3].astype(np.int64), cat[4].astype(bool), cat[5].astype(np.float64),
                   [str(files[i]) for i in run_file], [hashes[i] for i in run_file], np.asarray(run_class, np.int64),
                   tuple(channels), float(rate), length, stride, joints, topics,
                   run_source_step=np.asarray(steps, np.int64))
    if cache is not None:
        try:
            cache.parent.mkdir(parents=True, exist_ok=True)
            with atomic_output(cache) as fh:
                np.savez(fh, x=ws.x, y=ws.y, run=ws.run, joint=ws.joint, straddle=ws.straddle, end_s=ws.end_s,
                         run_class=ws.run_class, rate_hz=ws.rate_hz,
                         meta=json.dumps({"joints": joints, "topics": topics, "run_file": run_file,
                                          "source_steps": steps}))
        except OSError:
            pass  # an unwritable cache only costs time
    return ws


def run_class_of(fault_id: str | None, labels: np.ndarray) -> int:
    """The class a run is about: its simulated fault; for a labelled log from elsewhere, the most
    common non-normal class of its windows, else normal."""
    if class_of(fault_id) >= 0:
        return class_of(fault_id)
    lab = labels[labels >= 0]
    faulty = lab[lab != NORMAL_CLASS]
    return int(np.bincount(faulty).argmax()) if len(faulty) else NORMAL_CLASS


def split_by_run(ws: WindowSet, ratios=DEFAULT_SPLIT, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Window indices of train, validation and test, with every run wholly on one side.

    Runs are shuffled (seeded) within each class and dealt out in the given ratios, so
    overlapping windows of one run never land on two sides. With several arms, each arm keeps a
    normal run on the training side: its normal behaviour is fitted there.
    """
    rng = np.random.default_rng(seed)
    ratios = np.asarray(ratios, float) / np.sum(ratios)
    side = np.zeros(len(ws.run_class), np.int64)
    for c in np.unique(ws.run_class):
        runs = rng.permutation(np.flatnonzero(ws.run_class == c))
        n = len(runs)
        n_val = int(round(ratios[1] * n))
        n_test = int(round(ratios[2] * n))
        if n >= 3:  # every side gets a run of every class when there are enough
            n_val, n_test = max(1, n_val), max(1, n_test)
        n_train = max(1, n - n_val - n_test) if n else 0
        n_val = min(n_val, n - n_train)
        side[runs[n_train:n_train + n_val]] = 1
        side[runs[n_train + n_val:]] = 2
    if ws.run_arm is not None and len(ws.arms) > 1:
        for a in range(len(ws.arms)):
            normal = np.flatnonzero((ws.run_arm == a) & (ws.run_class == NORMAL_CLASS))
            if len(normal) and not (side[normal] == 0).any():
                side[normal[0]] = 0
    s = side[ws.run]
    return np.flatnonzero(s == 0), np.flatnonzero(s == 1), np.flatnonzero(s == 2)


def split_by_window(ws: WindowSet, ratios=DEFAULT_SPLIT, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The paper's split: windows shuffled at random, stratified by class (leaks across overlaps)."""
    rng = np.random.default_rng(seed)
    ratios = np.asarray(ratios, float) / np.sum(ratios)
    out = ([], [], [])
    for c in np.unique(ws.y):
        idx = rng.permutation(np.flatnonzero(ws.y == c))
        a = int(round(ratios[0] * len(idx)))
        b = a + int(round(ratios[1] * len(idx)))
        for k, part in enumerate((idx[:a], idx[a:b], idx[b:])):
            out[k].append(part)
    return tuple(np.sort(np.concatenate(o)) for o in out)


def split(ws: WindowSet, how: str = "run", ratios=DEFAULT_SPLIT, seed: int = 0):
    if how == "run":
        return split_by_run(ws, ratios, seed)
    if how == "window":
        return split_by_window(ws, ratios, seed)
    raise ConfigError(f"unknown split {how!r}; use 'run' or 'window'")
