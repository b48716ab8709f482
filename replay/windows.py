"""From a JointLog to model inputs: a uniform grid, input channels, sliding windows, labels.

Input channels (each [M, J] on the grid; ``reference``/``command`` need the reference topic, see
:data:`CHANNEL_SIGNALS` for what each needs; a log without a needed signal is refused by name):

    tracking_error     reference - position           (the paper's Delta-Sensor)
    velocity_error     reference velocity - velocity
    position, velocity, effort, reference, command
    actuator_residual  effort - command               (torque the actuator did not deliver as asked)
    fused              a * tracking_error + b * effort (the paper's Eq. 6; a = FUSED_A, b = FUSED_B)

The paper leaves a and b open; a = 10 /rad and b = 0.1 /(N m) bring a typical tracking error
(~0.05 rad) and a typical torque (~5 N m) to the same order, so neither term drowns the other.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import ConfigError, LogError, TooShortError
from .joint_log import SIGNALS, JointLog
from .timing import GAP_PERIODS

FUSED_A = 10.0  # 1/rad
FUSED_B = 0.1  # 1/(N m)
MULTI_CHANNELS = ("tracking_error", "velocity_error", "position", "velocity", "effort", "actuator_residual",
                  "reference", "reference_velocity", "command")
FUSED_CHANNELS = ("fused",)
INPUTS = {"multi": MULTI_CHANNELS, "fused": FUSED_CHANNELS}
# The log signals each input channel is made of (a channel not listed is the signal of its name).
CHANNEL_SIGNALS = {"tracking_error": ("reference", "position"), "velocity_error": ("reference_velocity", "velocity"),
                   "actuator_residual": ("effort", "command"), "fused": ("reference", "position", "effort")}
_REFERENCE_SIGNALS = ("reference", "reference_velocity", "command")
# What ``jointdiag train --signals`` names: the signals a robot logs. ``reference`` is the reference
# topic's positions and velocities; ``command`` its efforts (the torque the controller asked for).
ROBOT_SIGNALS = ("position", "velocity", "effort", "reference", "command")
_SIGNAL_PARTS = {"reference": ("reference", "reference_velocity")}


def signal_set(signals) -> tuple[str, ...]:
    """The log signals (of ``joint_log.SIGNALS``) that robot signal names stand for, checked."""
    signals = [s.strip() for s in signals if s.strip()]
    unknown = [s for s in signals if s not in ROBOT_SIGNALS]
    if unknown:
        raise ConfigError(f"unknown signal {unknown[0]!r}; use some of {', '.join(ROBOT_SIGNALS)}")
    if "position" not in signals:
        raise ConfigError("the signals must include position (the joint's own reading)")
    return tuple(p for s in ROBOT_SIGNALS if s in signals for p in _SIGNAL_PARTS.get(s, (s,)))


def robot_signals(log_signals) -> list[str]:
    """The robot signal names (for ``--signals``) of a set of log signals: the inverse of :func:`signal_set`."""
    have = set(log_signals)
    return [s for s in ROBOT_SIGNALS if set(_SIGNAL_PARTS.get(s, (s,))) <= have]


def multi_channels(signals=ROBOT_SIGNALS) -> tuple[str, ...]:
    """The multi-channel input a model trained on ``signals`` (robot signal names) reads: every channel
    whose signals are among them."""
    have = set(signal_set(signals))
    return tuple(c for c in MULTI_CHANNELS if set(CHANNEL_SIGNALS.get(c, (c,))) <= have)


def needed_signals(channels) -> list[str]:
    """The log signals the input channels are made of, in the order of first need."""
    return list(dict.fromkeys(s for c in channels for s in CHANNEL_SIGNALS.get(c, (c,))))


def dead_signals(signals, names, channels) -> list[str]:
    """"SIGNAL of JOINT" for each signal the ``channels`` need that has no finite sample of a joint in
    ``signals`` ({signal: [M, J]}, joints ``names``): nothing of that joint to read, as if it were not logged."""
    return [f"{k} of {name}" for k in needed_signals(channels) if signals.get(k) is not None
            for name, finite in zip(names, np.isfinite(signals[k]).any(0)) if not finite]


def require_signals(log: JointLog, channels) -> None:
    """Refuse, naming them, the channels a log cannot give because it lacks their signals, and say what
    would work: the topic flag, or a model trained on the signals the log has."""
    missing = [s for s in needed_signals(channels) if s not in log.signals]
    if not missing:
        return
    chans = [c for c in channels if set(CHANNEL_SIGNALS.get(c, (c,))) & set(missing)]
    have = f"{log.topic} has {', '.join(log.signals)}"
    if log.reference_topic:
        have += f"; its reference topic {log.reference_topic} gives {', '.join(s for s in _REFERENCE_SIGNALS if s in log.signals) or 'nothing'}"
    works = f"a model trained with --signals {','.join(robot_signals(log.signals))} would read it"
    if set(missing) <= set(_REFERENCE_SIGNALS) and log.reference_unused:
        raise LogError(f"input channels {', '.join(chans)} need the reference and command topic: "
                       f"{log.reference_unused}", log.path)
    if set(missing) <= set(_REFERENCE_SIGNALS) and not log.reference_topic:
        raise LogError(f"input channels {', '.join(chans)} need the reference and command topic, which this log "
                       f"lacks ({have}); name it with --reference-topic, or {works}", log.path)
    raise LogError(f"input channels {', '.join(chans)} need {', '.join(missing)}, which this log lacks ({have}); "
                   f"{works}", log.path)


def fused_signal(reference: np.ndarray, position: np.ndarray, effort: np.ndarray) -> np.ndarray:
    """The paper's Eq. 6 fault signal: a * (reference - position) + b * effort."""
    return FUSED_A * (reference - position) + FUSED_B * effort


def sliding_windows(array: np.ndarray, length: int, stride: int) -> np.ndarray:
    """Windows along axis 0 without copying: shape [W, length, *array.shape[1:]], read-only.

    Window ``w`` is ``array[w * stride : w * stride + length]``; a tail shorter than a window is dropped.
    """
    array = np.asarray(array)
    if length < 1 or stride < 1:
        raise ValueError(f"window length and stride must be >= 1, got {length} and {stride}")
    n = array.shape[0]
    count = 0 if n < length else (n - length) // stride + 1
    return np.lib.stride_tricks.as_strided(array, shape=(count, length, *array.shape[1:]),
                                           strides=(array.strides[0] * stride, *array.strides), writeable=False)


@dataclass
class Resampled:
    """A log on a uniform grid: every array is [M, J]."""

    time_ns: np.ndarray  # int64 [M], absolute
    rate_hz: float
    names: list[str]
    signals: dict[str, np.ndarray]  # position, velocity, effort (+ reference, reference_velocity, command)
    valid: np.ndarray  # bool [M, J]: False inside gaps
    labels: np.ndarray  # int64 [M, J], -1 where unknown
    gaps: list[tuple[str, float, float]] = field(default_factory=list)  # (joint, start s, end s)
    source_rate_hz: float | None = None  # the log's own median rate, before resampling (None: rate_hz)

    @property
    def time_s(self) -> np.ndarray:
        return (self.time_ns - self.time_ns[0]) / 1e9

    @property
    def source_step(self) -> int:
        """Grid samples per sample of the log (1 unless resampled up, 2 for a 50 Hz log on a 100 Hz grid): a grid
        finer than the log's interpolates between its samples, whose noise is the log's alone."""
        return max(1, round(self.rate_hz / (self.source_rate_hz or self.rate_hz)))


def resample(log: JointLog, rate_hz: float | None = None, gap_periods: float = GAP_PERIODS) -> Resampled:
    """Linear interpolation onto a grid at ``rate_hz`` (default: the log's own median rate).

    Missing samples (NaN, infinite, a joint absent from some messages) are interpolated over
    when the hole is short; holes longer than ``gap_periods`` periods are gaps: the grid
    points inside them are marked invalid and reported, never filled in.
    """
    if len(log) < 2:
        raise TooShortError(f"the log holds {len(log)} sample(s)", log.path)
    rate = float(rate_hz or log.rate_hz)
    t0 = int(log.time_ns[0])
    m = int((log.time_ns[-1] - t0) * rate // 1e9) + 1
    grid_ns = t0 + np.round(np.arange(m) * (1e9 / rate)).astype(np.int64)
    tg = (grid_ns - t0).astype(np.float64)
    traw = (log.time_ns - t0).astype(np.float64)
    max_hole = gap_periods * 1e9 / min(rate, log.rate_hz or rate)

    sources = {name: getattr(log, name) for name in log.signals}
    J = len(log.names)
    signals = {k: np.full((m, J), np.nan) for k in sources}
    valid = np.ones((m, J), bool)
    gaps = []
    for j, joint in enumerate(log.names):
        present = [k for k, v in sources.items() if np.isfinite(v[:, j]).any()]  # an all-NaN channel is absent
        if not present:
            valid[:, j] = False
            gaps.append((joint, 0.0, float(tg[-1] / 1e9)))
            continue
        ok = np.logical_and.reduce([np.isfinite(sources[k][:, j]) for k in present])
        t_ok = traw[ok]
        if len(t_ok) < 2:
            valid[:, j] = False
            continue
        for k in present:
            signals[k][:, j] = np.interp(tg, t_ok, sources[k][ok, j])
        # Holes: between consecutive good samples, and from the grid's start / to its end (where
        # another signal of the joint starts earlier or ends later).
        edges = np.concatenate([[min(tg[0], t_ok[0])], t_ok, [max(tg[-1], t_ok[-1])]])
        wide = np.flatnonzero(np.diff(edges) > max_hole)
        for w in wide:
            a, b = edges[w], edges[w + 1]
            inside = (tg > a if w else tg >= a) & (tg < b if w < len(edges) - 2 else tg <= b)
            if inside.any():
                valid[inside, j] = False
                gaps.append((joint, float(max(a, 0.0) / 1e9), float(min(b, tg[-1]) / 1e9)))
    return Resampled(grid_ns, rate, list(log.names), signals, valid, log.labels(grid_ns), gaps, log.rate_hz or rate)


def input_channels(res: Resampled, channels: tuple[str, ...] | list[str], path=None) -> np.ndarray:
    """The named input channels stacked as [M, J, C] (:func:`require_signals` names what a log lacks)."""
    s = res.signals
    unknown = [c for c in channels if c not in CHANNEL_SIGNALS and c not in SIGNALS]
    if unknown:
        raise ValueError(f"unknown input channel {unknown[0]!r}")
    missing = [x for x in needed_signals(channels) if x not in s]
    if missing:
        raise LogError(f"input channels need {', '.join(missing)}, which this log lacks", path)
    make = {
        "tracking_error": lambda: s["reference"] - s["position"],
        "velocity_error": lambda: s["reference_velocity"] - s["velocity"],
        "actuator_residual": lambda: s["effort"] - s["command"],
        "fused": lambda: fused_signal(s["reference"], s["position"], s["effort"]),
    }
    out = []
    for c in channels:
        if c in make:
            out.append(make[c]())
        else:
            out.append(s[c])
    return np.stack(out, axis=-1)


@dataclass
class LogWindows:
    """All windows of one log, per joint: x is [J, W, C, L] float32 (a read-only view of the log's series)."""

    x: np.ndarray
    labels: np.ndarray  # [J, W] class at the window's end (-1 unknown)
    straddle: np.ndarray  # [J, W] True where the class changes inside the window
    usable: np.ndarray  # [J, W] False where the window touches a gap or non-finite value
    start_s: np.ndarray  # [W] time of the first sample, from the log start
    end_s: np.ndarray  # [W] time of the last sample
    names: list[str]


def window_log(res: Resampled, channels, length: int, stride: int, path=None,
               extra: np.ndarray | None = None) -> LogWindows:
    """Slice a resampled log into windows of ``length`` samples every ``stride`` samples.

    ``extra`` [M, J, K] are channels computed elsewhere on the same grid (a model's torque
    residuals), appended after ``channels``.
    """
    if len(res.time_ns) < length:
        raise TooShortError(f"the log has {len(res.time_ns)} samples at {res.rate_hz:g} Hz, fewer than one "
                            f"window of {length}", path)
    feats = input_channels(res, channels, path)  # [M, J, C]
    if extra is not None:
        feats = np.concatenate([feats, np.asarray(extra, feats.dtype)], axis=-1)
    series = np.ascontiguousarray(feats.transpose(1, 2, 0), dtype=np.float32)  # [J, C, M]
    # Windows as a read-only view of the series (no copy of the overlapping samples): [J, W, C, L].
    x = np.lib.stride_tricks.sliding_window_view(series, length, axis=2)[:, :, ::stride].transpose(0, 2, 1, 3)
    valid = sliding_windows(res.valid & np.isfinite(feats).all(-1), length, stride).all(axis=1).T
    lab = sliding_windows(res.labels, length, stride)  # [W, L, J]
    labels = lab[:, -1, :].T.copy()
    straddle = (lab != lab[:, -1:, :]).any(axis=1).T
    starts = np.arange(x.shape[1]) * stride
    t = res.time_s
    return LogWindows(x, labels, straddle, valid, t[starts], t[starts + length - 1], list(res.names))
