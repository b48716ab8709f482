"""The streaming replay engine: a log's windows in time order, each as soon as it is complete.

A live system sees a window when its last sample arrives; ``stream_windows`` yields the
windows of all joints ending at one grid time together, at that moment: at once with
``speed=None`` (as fast as possible) or paced at ``speed`` times real time. Each window uses
only samples up to its end.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .joint_log import JointLog, read_joint_log
from .windows import Resampled, require_signals, resample, window_log


@dataclass
class WindowStep:
    """The windows of every joint that end at one time."""

    index: int  # window number in the log
    start_s: float  # first sample, seconds from the log start
    end_s: float  # last sample
    x: np.ndarray  # [J, C, L] float32
    labels: np.ndarray  # [J] ground-truth class at the end, -1 unknown
    straddle: np.ndarray  # [J]
    usable: np.ndarray  # [J]
    arrived: float  # perf_counter() when the last sample was due (paced) or produced (max speed)


def stream_windows(log: JointLog | str | Path, channels, length: int, stride: int, rate_hz: float | None = None,
                   speed: float | None = None, start_s: float | None = None, end_s: float | None = None,
                   resampled: Resampled | None = None, extra=None, **read_options) -> Iterator[WindowStep]:
    """Yield :class:`WindowStep` in time order; ``start_s``/``end_s`` bound the window ends.

    ``extra``: channels [M, J, K] on the resampled grid to append (see :func:`window_log`), or a
    function of the :class:`Resampled` log that returns them.
    """
    if not isinstance(log, JointLog):
        log = read_joint_log(log, **read_options)
    require_signals(log, channels)
    res = resampled or resample(log, rate_hz)
    w = window_log(res, channels, length, stride, log.path, extra=extra(res) if callable(extra) else extra)
    wall0 = time.perf_counter()
    first_end = None
    for k in range(len(w.end_s)):
        if start_s is not None and w.end_s[k] < start_s:
            continue
        if end_s is not None and w.end_s[k] > end_s:
            break
        if first_end is None:
            first_end = w.end_s[k]
        due = wall0 + (w.end_s[k] - first_end) / speed if speed else time.perf_counter()
        if speed:
            delay = due - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        yield WindowStep(k, float(w.start_s[k]), float(w.end_s[k]), w.x[:, k], w.labels[:, k], w.straddle[:, k],
                         w.usable[:, k], due)
