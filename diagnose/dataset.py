"""Training and test data: logs read once, grouped by robot (arm), windowed with that robot's residuals.

The residual channels depend on a fitted model of the robot (``preprocess.RobotModel``), and
that model needs the whole arm's motion, so windows are cut from the logs held in memory
(a 40 s run at 100 Hz is ~200 kB a joint) rather than from a cache of raw windows: the data
set is re-windowed for each robot's model. A run's robot is its ``arm_id`` metadata (written by
``jointdiag simulate --randomize``), else its arm's name (from its JointState topic).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from replay import (DEFAULT_STRIDE, DEFAULT_WINDOW, INPUTS, NO_TRUTH, NORMAL_CLASS, OTHER_FAULT, ConfigError,
                    LogError, Resampled, WindowSet, file_hash, find_logs, multi_channels, read_arm_logs,
                    require_signals, resample, run_class_of, window_log)

from .preprocess import RobotModel, window_channels

ARM_KEY = "arm_id"  # the run metadata key naming a run's robot
SAME_RATE = 0.01  # logs whose median rates are this share apart run at one rate (a jittered log's median wanders)


@dataclass
class LogSet:
    """Logs on one grid (resampled), with what a training set needs of each run."""

    files: list[str]
    hashes: list[str]
    logs: list[Resampled]
    arm: list[str]  # the robot of each run ("" when the logs do not say)
    run_class: np.ndarray  # int64 [runs]: the class each run is about
    channels: tuple[str, ...]
    input_name: str
    rate_hz: float
    length: int
    stride: int
    onset_s: list[dict] = field(default_factory=list)  # per run: joint -> onset of its fault
    topics: list[str] = field(default_factory=list)  # each run's JointState topic (a log may hold several arms)
    time_source: str = "log"  # the times the logs were read by (the read options', every log's)

    def __len__(self) -> int:
        return len(self.files)

    @property
    def source_rate_hz(self) -> list[float]:
        """Each log's own median rate, before resampling."""
        return [res.source_rate_hz or res.rate_hz for res in self.logs]

    @property
    def arms(self) -> list[str]:
        return sorted(set(self.arm))

    def runs_of(self, arm: str) -> np.ndarray:
        return np.flatnonzero(np.asarray(self.arm) == arm)

    def normal_runs(self, runs: np.ndarray) -> np.ndarray:
        return runs[self.run_class[runs] == NORMAL_CLASS]

    def fit_robot(self, runs: np.ndarray) -> RobotModel:
        """A robot model from the normal ones among ``runs`` (all of one robot)."""
        normal = self.normal_runs(np.asarray(runs))
        if not len(normal):
            arm = self.arm[runs[0]] if len(runs) else ""
            raise ConfigError(f"no normal runs{f' of arm {arm}' if arm else ''} to fit its normal behaviour on; "
                              "simulate normal (F10) runs too")
        return RobotModel.fit([self.logs[i] for i in normal], self.channels)

    def windows(self, robot_of_run: Callable[[int], RobotModel | None], runs=None, labelled_only: bool = True,
                keep_straddling: bool = False, outside: bool = False) -> WindowSet:
        """Windows of ``runs`` (all by default) with each run's residuals (its robot model's) appended.

        Windows with unknown labels (``labelled_only``; ``outside`` keeps those of a fault outside the ten,
        labelled ``OTHER_FAULT``), touching a gap, or straddling a fault onset are left out.
        """
        runs = range(len(self)) if runs is None else runs
        parts = []
        for r in runs:
            robot = robot_of_run(r)
            res = self.logs[r] if robot is None else robot.prepare(self.logs[r])
            w = window_log(res, self.channels, self.length, self.stride, self.files[r],
                           extra=None if robot is None else robot.residuals(res, self.length))
            keep = w.usable & (keep_straddling | ~w.straddle)
            if labelled_only:
                keep &= (w.labels >= 0) | (outside & (w.labels == OTHER_FAULT))
            jj, ww = np.nonzero(keep)
            parts.append((w.x[jj, ww], w.labels[jj, ww], np.full(len(jj), r), jj, w.straddle[jj, ww], w.end_s[ww]))
        if not parts or not sum(len(p[0]) for p in parts):
            raise LogError("no usable windows (every window is unlabelled, in a gap or shorter than the window)",
                           Path(self.files[0]) if self.files else None)
        cat = [np.concatenate([p[i] for p in parts]) for i in range(6)]
        arms = self.arms
        channels = window_channels(self.channels)
        return WindowSet(cat[0].astype(np.float32), cat[1].astype(np.int64), cat[2].astype(np.int64),
                         cat[3].astype(np.int64), cat[4].astype(bool), cat[5].astype(np.float64), self.files,
                         self.hashes, self.run_class, channels, self.rate_hz, self.length, self.stride,
                         joints=[list(res.names) for res in self.logs], topics=list(self.topics),
                         run_arm=np.array([arms.index(a) for a in self.arm]), arms=arms,
                         run_source_step=np.array([res.source_step for res in self.logs], np.int64))


def load_windows(data, input_name: str = "multi", window: int = DEFAULT_WINDOW, stride: int = DEFAULT_STRIDE,
                 rate_hz: float | None = None, progress: bool = True, labelled: bool = True,
                 signals=None, channels=None, **read_options) -> LogSet:
    """Read the logs of ``data`` (files, folders, globs) onto one grid for one of the model inputs.

    ``signals`` (robot signal names, ``replay.ROBOT_SIGNALS``) narrows the multi input to the
    channels those signals make (``replay.multi_channels``); ``channels`` names them directly (a
    trained model's). ``labelled=False`` accepts logs without ground truth (a robot's normal
    operation for calibration: they are taken as normal).
    """
    if input_name not in INPUTS:
        raise ConfigError(f"unknown input {input_name!r}; use one of {', '.join(INPUTS)}")
    if signals is not None and input_name != "multi":
        raise ConfigError(f"--signals chooses the channels of the multi input; the {input_name} input has its own")
    channels = tuple(channels or (multi_channels(signals) if signals is not None else INPUTS[input_name]))
    if window < 8 or stride < 1:
        raise ConfigError(f"window must be >= 8 samples and stride >= 1, got {window} and {stride}")
    files = find_logs(data)
    if not files:
        raise LogError("holds no .mcap logs", Path(data if isinstance(data, (str, Path)) else data[0]))
    runs, logs, arms, classes, onsets, topics, rate = [], [], [], [], [], [], rate_hz
    for f in tqdm(files, desc="read logs", unit="log", disable=not progress or None, leave=False):
        for log in read_arm_logs(f, **read_options):  # every arm of a log is a run of its own
            require_signals(log, channels)
            first = logs[0].source_rate_hz if logs else None
            if rate_hz is None and first and abs(log.rate_hz - first) > SAME_RATE * first:
                raise ConfigError(f"it runs at {log.rate_hz:.1f} Hz, the first log ({runs[0]}) at {first:.1f} Hz: "
                                  "a model reads one rate; choose it with --rate HZ", f)
            res = resample(log, rate)
            rate = rate or res.rate_hz
            if labelled:
                classes.append(run_class_of(log.run.get("fault_id"), res.labels))
            else:  # a robot's own logs: normal operation by the user's word
                res.labels = np.where(res.labels == NO_TRUTH, NORMAL_CLASS, res.labels)  # a fault stays one
                classes.append(NORMAL_CLASS)
            runs.append(f)
            logs.append(res)
            arms.append(log.run.get(ARM_KEY) or log.arm)  # a simulated arm's id, else the arm's topic
            onsets.append(log.fault_onsets())
            topics.append(log.topic)
    hashes = {f: file_hash(f) for f in files}
    return LogSet([str(f) for f in runs], [hashes[f] for f in runs], logs, arms, np.asarray(classes, np.int64),
                  channels, input_name, float(rate), window, stride, onsets, topics,
                  read_options.get("time_source", "log"))
