"""What a model knows about *normal* behaviour, and what it does to raw windows before the network.

In a closed loop a sensor fault hides from the tracking error (the controller tracks the faulty
reading); it shows in the consistency of torque and motion. ``TorqueModel`` is a linear
inverse-dynamics model of the robot, fitted by least squares on its *normal* runs only: each
joint's torque command from the reference motion of the whole arm (``regressors``), and two
channels are appended to the network's input: ``command_residual = command - model`` and
``effort_residual = effort - model``. On a normal joint both are near zero; an offset or a gain
on the sensor or the actuator leaves a clear trace, and the effort residual is free of an
actuator offset's constant, so a sensor fault on top of one (F5 against F1) still shows.

A model trained on fewer signals (``jointdiag train --signals``) keeps what it can
(:func:`torque_spec`): without a command the model predicts the delivered effort and only
``effort_residual`` is appended; without a reference it reads the motion from the measured
position and velocity (noisier, but a frozen or zeroed reading still breaks the consistency).

``TrackingModel`` is the other half of normal behaviour: each joint's position from its own
reference (a servo's lag, gain and offset, linear in r, r', r'' and 1), appended as
``tracking_residual``. A leader-follower pair tracks with a lag that makes the plain tracking
error as large as a 0.05 rad encoder offset; the residual of the lag model is a few
milliradians, so a frozen, zeroed or offset reading stands out at once. ``ActuatorModel`` puts
a robot's command in the terms of its effort sensor (a current, a torque with the gravity the
robot compensates by itself) before anything compares the two. ``RobotModel`` holds the three,
fitted together on a robot's normal logs.

``Normalizer`` standardises every channel against normal behaviour. What depends on the robot
(the torque-scale channels and the tracking errors, ``ROBOT_SCALED``) is fitted per robot: per
simulated arm at training, by ``jointdiag calibrate`` on a real one. What carries the class
(positions and velocities: a sensor stuck at 0.3 rad against one reading 0) keeps the training
statistics, so calibration never moves a class.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np

from replay import FAULTS, NORMAL_CLASS, LogError, Resampled

RESIDUAL_CHANNELS = ("command_residual", "effort_residual")
TRACKING_CHANNEL = "tracking_residual"
# Not a network input: the health check's sensor-fault detector (TorqueModel.signature_scores), carried in
# the raw windows after the network's channels, its value at a window's last sample.
SIGNATURE_CHANNEL = "sensor_signature"
# The same over a span of this many windows ending at the window's last sample, a detector of its own: a small
# reading fault that lasts (an offset of 0.1 rad on a 6-joint arm's torques at 10 dB) stays below the threshold
# over one window, while over several its evidence adds up and the noise averages out. Chosen on the 14
# multi-joint development arms (seeds 80,000 and 90,000), both spans together: 3, 5 and 8 windows gave +0.7, +0.9
# and +0.5 points on average; the longer span alone in the window's place cost two 3-joint arms 1 and 2 points.
SIGNATURE_LONG_CHANNEL = "sensor_signature_long"
SIGNATURE_LONG_WINDOWS = 5
# And over the window, how much of what the two signatures explain the gain's alone explains against the offset's
# alone (TorqueModel.signature_scores): which of the two reading faults it is (health.READING_GAIN_SHARE).
SIGNATURE_GAIN_CHANNEL = "sensor_gain_share"
# And over the window, on each joint, the evidence for a reading offset of the size the network learnt both offsets
# (F5) with against none: the log-likelihood ratio of the offset's least-squares estimate from the offset's signature
# alone (TorqueModel.signature_scores), which tells F5 from F1 where the network, reading one joint, cannot.
SIGNATURE_OFFSET_CHANNEL = "sensor_offset_evidence"
TRAINED_READING_OFFSET = next(f.f_b for f in FAULTS if f.f_b != 0.0 and f.f_a != 0.0)  # rad, F5's
NOT_HELD = -1.0  # a signature's score where the log does not yet hold its span (a ratio is >= 0): no say there
NOT_POINTED = -1.0  # the gain share off the joint the signature points at, and before the log holds the window
# On one joint, where the signature is no detector (TorqueModel.has_signature), it points at the joint only where
# it explains more of the window's residual than it leaves (its F ratio above this): a window straddling a fault's
# onset it explains less, and there its split had moved 5 of the 63 onsets of the 1-joint development arms (3 later
# by 0.3-1.2 s); with this none, and the same windows named as without it (0.5 or 2 instead of 1: the same).
SPLIT_EXPLAINED = 1.0
ACTUATOR_SIGNALS = ("actuator_residual", "command")  # the raw channels the actuator detector reads
# The actuator detector over a span of this many windows ending at the window's last sample, a detector of its own
# as the signature's longer span is (where the torque model's target is the command): a small actuator offset that
# lasts (5 N m against a 6-joint arm's torques at 10 dB) stays below the threshold over one window, while over
# several the noise averages out and its evidence does not.
ACTUATOR_LONG_CHANNEL = "actuator_long"
ACTUATOR_LONG_WINDOWS = SIGNATURE_LONG_WINDOWS
# [N_CLASSES, 2]: what each actuator fault of the ten (and a healthy actuator) delivers for a command c, gain * c +
# offset (none has a dead zone), by class index; NaN for the reading's faults, which have no say in the effort.
DELIVERY = np.array([(f.rho, f.f_a) if f.rho != 1.0 or f.f_a != 0.0 or f.is_normal else (np.nan, np.nan)
                     for f in FAULTS])
MISFIT_FLOOR = 1e-6  # relative to the residual's energy: the least noise a window may have (below: rounding)
# Bursts of noise on a reading (a loose connector, a failing encoder) change its noise for a while, which none of the
# ten does (each keeps the sensor's noise): reading_noise_scores compares the noisiest span of a window with the
# whole window. A span is this share of the window (0.22 s of 216 samples at 100 Hz), one every quarter span; its
# NOISE_TRIM largest squared second differences are left out, so that one jump (the onset of a zeroed or offset
# reading, an impact at a joint's limit: two samples of the second difference) or one outlying sample (three) does
# not count as noise. On a log resampled to a finer grid (``Resampled.source_step`` grid samples to one of the
# log's), the difference is taken over that many samples and NOISE_TRIM times as many left out: an interpolated
# grid's second difference is near nil between the log's samples, which drowned the median (a 50 Hz log on a
# 100 Hz grid: normal windows scoring up to thousands, above noise bursts).
NOISE_SPAN = 0.1
NOISE_TRIM = 3
NOISE_CHUNK = 512  # windows scored at a time: their sorted spans take ~8 times the windows' memory
# The actuator map (ActuatorModel) replaces a joint's command as logged where it takes at least this share off the
# energy of effort minus command on the normal logs: a unit or gravity takes nearly all of it, noise < 1 %.
ACTUATOR_MAP_MIN_SHARE = 0.05
# A reading that stays exactly the same over a window's tail while its reference moves more than this is frozen:
# an encoder's steps are far finer (1e-4 rad and less), so a joint that follows such a motion reads it change.
FROZEN_MOTION_RAD = 0.01
# A window's effort is no torque where its mean is within this many standard errors (its own spread over the
# root of its length) of zero: a dead drive's reading is its noise; a stuck one's a constant away from it.
ZERO_TORQUE_SE = 3.0
# ... or within this share of the robot's normal effort spread: the development arms' stuck actuators (30 N m)
# were 0.029 of it and more, a dead drive's sensor offset or filtered noise a few thousandths
ZERO_TORQUE_SHARE = 0.01
# Of the window, its last samples, where the effort's and the reading's tests look (a quarter of the 216 is 0.54 s
# at 100 Hz): a window across the onset of a dead drive or a frozen reading holds what it read before.
ONSET_TAIL = 0.25
ROBOT_SCALED = ("tracking_error", "velocity_error", "effort", "command", "actuator_residual", *RESIDUAL_CHANNELS,
                TRACKING_CHANNEL)
MOTION_SIGNALS = {"reference": ("reference", "reference_velocity"), "position": ("position", "velocity")}
COMPRESS = 1.0  # k of the asinh compression: linear within one normal spread, logarithmic beyond
COULOMB_SMOOTHING = 0.01  # rad/s, as the friction model: tanh(v / eps) instead of sign(v)
MAX_FIT_ROWS = 60_000  # samples a least-squares fit uses: plenty for <= ~100 weights a joint
RIDGE = 1e-8  # relative ridge on the standardised regressors, for conditioning only
SIGNATURE_STEP = 1e-3  # rad, and relative for a gain: the finite difference of the torque model's sensitivity
SIGNATURE_RIDGE = 1e-6  # relative, on the 2 x 2 normal equations (a joint at rest has no gain signature)
# The signatures move with the arm's motion (references below ~1 Hz), so they are computed at this rate and
# interpolated: each is a whole-arm torque model evaluation (at the log's rate they took a 10-minute 6-joint
# 50 Hz log's diagnosis from 1 s to 2.7 s); on development arms 10 Hz and the log's 100 Hz gave the same verdicts
# to 0.03 points.
SIGNATURE_RATE_HZ = 10.0


def _explained(g11, g12, g22, b1, b2):
    """b' G^-1 b of the 2 x 2 normal equations G = [[g11, g12], [g12, g22]], b = [b1, b2], in closed form."""
    return (g22 * b1 ** 2 - 2 * g12 * b1 * b2 + g11 * b2 ** 2) / (g11 * g22 - g12 ** 2)


def _rowdot(x, y):
    """[M]: each row's dot product of [M, J] arrays (no [M, J] product in between)."""
    return np.einsum("mj,mj->m", x, y)


def _f_ratio(explained, energy):
    """The energy explained over the energy left (an F ratio), 0 where a window has none."""
    return explained / np.maximum(energy - explained, 1e-9 * energy + 1e-12)


def actuator_scores(residual: np.ndarray, command: np.ndarray) -> np.ndarray:
    """[N]: how well an actuator fault explains windows [N, L] of a joint's actuator residual (effort
    minus command): the part of it an offset and a gain on the command explain (least squares on
    [1, command]) over the rest, an F ratio like the sensor signature's.

    A healthy actuator delivers what it is asked, and the residual is the effort sensor's noise: it
    averages out over a window, while an offset or a gain does not. On an arm whose torques are
    large against a fault (outside the training ranges) the network's per-sample view misses a
    gain of 0.8 that this ratio, over a whole window, reads at several times its normal tail.
    """
    a, c = np.nan_to_num(residual.astype(np.float64)), np.nan_to_num(command.astype(np.float64))
    return _actuator_ratio(a.shape[1], c.sum(1), (c * c).sum(1), a.sum(1), (a * c).sum(1), (a * a).sum(1))


def actuator_misfits(residual: np.ndarray, command: np.ndarray, classes: np.ndarray) -> np.ndarray:
    """[N]: how far windows [N, L] of a joint's effort minus command are from what the actuator fault of the ten named
    for each (``classes``, ``DELIVERY``; a healthy actuator for ``NORMAL_CLASS``; NaN for the reading's faults)
    delivers, from its start or from any sample on (a window across the onset is normal before it): the
    residual energy of that delivery at the best onset, beyond that of an offset and a gain fitted freely, over the
    noise those leave. About chi-square of two degrees of freedom where the window is that fault (or normal); a fault
    of another shape (a dead zone) or size (a gain of 0.5) reads far beyond."""
    a, c = np.nan_to_num(residual.astype(np.float64)), np.nan_to_num(command.astype(np.float64))
    n = a.shape[1]
    sc, scc, sa, sac, saa = c.sum(1), (c * c).sum(1), a.sum(1), (a * c).sum(1), (a * a).sum(1)
    det = n * scc - sc ** 2
    varies = det > MISFIT_FLOOR * n * scc  # a command held constant (saturated): its gain is its offset
    with np.errstate(divide="ignore", invalid="ignore"):  # (not where the command is held: an offset alone there)
        affine = _explained(n, sc, scc, sa, sac)  # what [1, c] explains
    free = np.maximum(saa - np.where(varies, affine, sa ** 2 / n), 0.0)
    noise = np.maximum(free / (n - 2), MISFIT_FLOOR * saa / n + 1e-300)
    gain, offset = DELIVERY[np.asarray(classes)].T  # (NaN carries through to the result)
    healthy = np.cumsum(a * a, axis=1)  # a healthy actuator's residual energy to each sample
    faulty = np.cumsum((a + (1.0 - gain[:, None]) * c - offset[:, None]) ** 2, axis=1)
    # healthy before each sample and faulty from it (from the first: faulty throughout)
    onset = np.minimum(faulty[:, -1], (healthy[:, :-1] + faulty[:, -1:] - faulty[:, :-1]).min(1, initial=np.inf))
    return (np.minimum(onset, saa) - free) / noise


def reading_noise_scores(position: np.ndarray, step: int = 1) -> np.ndarray:
    """[N]: how much noisier windows [N, L] of a joint's position reading are over their noisiest span than over the
    whole window: the mean square of the reading's second difference over a span of ``NOISE_SPAN`` of the window
    (its ``NOISE_TRIM`` largest left out), at its largest, over the median of the window's nonzero ones. ``step``:
    the grid samples per sample of the log (``Resampled.source_step``), the second difference's lag.

    At a robot's rates a smooth motion's second difference is far below a sensor's noise, so this reads the noise,
    and as a ratio within the window it needs no unit and no level of the sensor's own (which a simulated reading's
    sets by its signal's power). A reading frozen over part of the window (no difference at all) has no say in the
    median; with fewer moving samples than a span (frozen, or noise-free and at rest) the window scores 0."""
    n, length = position.shape
    trim = NOISE_TRIM * step
    span = max(trim + 2, round(NOISE_SPAN * length))
    out = np.zeros(n)
    if length - 2 * step < span:
        return out
    for lo in range(0, n, NOISE_CHUNK):
        chunk = position[lo:lo + NOISE_CHUNK].astype(np.float64)
        d1 = chunk[:, step:] - chunk[:, :-step]
        d2 = d1[:, step:] - d1[:, :-step]  # (with step 1 np.diff's, to the bit)
        energy = d2 * d2
        ordered = np.sort(energy, axis=1)
        moving = (ordered > 0).sum(1)  # the nonzero ones, sorted last
        last = ordered.shape[1] - 1
        median = ordered[np.arange(len(ordered)), np.minimum(last + 1 - moving + moving // 2, last)]
        spans = np.sort(np.lib.stride_tricks.sliding_window_view(energy, span, axis=1)[:, ::max(1, span // 4)], -1)
        loudest = spans[..., :-trim].mean(-1).max(1)
        ok = moving >= span
        out[lo:lo + NOISE_CHUNK] = np.where(ok, loudest / np.where(ok, median, 1.0), 0.0)
    return out


def actuator_span_scores(effort: np.ndarray, command: np.ndarray, span: int) -> np.ndarray:
    """[M, J]: :func:`actuator_scores` of a log's effort minus command [M, J] over the ``span`` samples ending at
    each sample (``NOT_HELD`` before the log holds it), from running sums."""
    a, c = np.nan_to_num(effort - command), np.nan_to_num(command)  # a gap's samples add nothing
    out = np.full(a.shape, NOT_HELD)
    if span > len(a):
        return out
    out[span - 1:] = _actuator_ratio(span, *(_spanned(_cumulative(x), span) for x in (c, c * c, a, a * c, a * a)))
    return out


def _cumulative(a: np.ndarray) -> np.ndarray:
    """Running sums along time after a row of zeros: every span's sum is a difference of two rows."""
    return np.concatenate([np.zeros((1, *a.shape[1:])), np.cumsum(a, axis=0)])


def _spanned(c: np.ndarray, span: int) -> np.ndarray:
    """From :func:`_cumulative` sums, the sums over each span of samples ending at a sample: [M - span + 1, ...]."""
    return c[span:] - c[:-span]


def _touches_gap(valid: np.ndarray, span: int) -> np.ndarray:
    """[M, J] bool: where the ``span`` samples ending at a sample take in one outside ``valid`` [M, J] (inside a
    gap the grid holds an interpolation, not a reading)."""
    out = np.zeros(valid.shape, bool)
    if span <= len(valid):
        out[span - 1:] = _spanned(_cumulative(~valid), span) > 0
    return out


def _actuator_ratio(n, sc, scc, sa, sac, saa):
    """The F ratio of an offset and a gain on the command, from the sums over n samples of c, c^2, a, a c, a^2."""
    # relative to each diagonal term, so the scores keep no unit; a constant command's gain is its offset
    g11, g22 = n * (1 + SIGNATURE_RIDGE), scc * (1 + SIGNATURE_RIDGE) + 1e-12
    return _f_ratio(_explained(g11, sc, g22, sa, sac), saa)  # G = [[n, sum c], [., sum c^2]]


def couplings(r: np.ndarray, rd: np.ndarray, rdd: np.ndarray) -> np.ndarray:
    """[M, J, J, 2]: the inertia and Coriolis terms of every pair of links (a, b) (:func:`regressors`),
    computed once for all the joints of an arm."""
    th, thd, thdd = np.cumsum(r, -1), np.cumsum(rd, -1), np.cumsum(rdd, -1)
    d = th[:, :, None] - th[:, None, :]
    return np.stack([np.cos(d) * thdd[:, None, :], np.sin(d) * thd[:, None, :] ** 2], axis=-1)


def _pair_columns(joint: int, joints: int) -> np.ndarray:
    """[a >= joint, b, 2]: which pair terms are regressors of ``joint`` (a link's Coriolis term on itself is 0)."""
    same = np.arange(joint, joints)[:, None] == np.arange(joints)[None, :]
    return ~np.stack([np.zeros_like(same), same], axis=-1)


def regressors(r: np.ndarray, rd: np.ndarray, rdd: np.ndarray, joint: int,
               pairs: np.ndarray | None = None) -> np.ndarray:
    """The inverse-dynamics regressors of ``joint`` [M, F] from the whole arm's motion (each [M, J]).

    For a serial planar arm with absolute link angles th = cumsum(q), the torque at joint i is
    linear in the arm's parameters with these regressors (links a >= i are carried by joint i):
      gravity      cos th_a, sin th_a
      inertia      cos(th_a - th_b) th''_b             (b = a: th''_a)
      Coriolis     sin(th_a - th_b) th'_b^2            (a != b)
      rotor        q''_i (a geared joint's armature; for i = 1 it is th''_1 already)
      friction     q'_i, tanh(q'_i / eps), and a constant.
    Exact for the simulated arms; on another kinematic chain an approximation whose error the
    robot's own normalisation absorbs. One joint: [cos r, sin r, r'', r', tanh(r'/eps), 1].
    Columns: gravity (cos, then sin, a = i..J-1), then for each a and b inertia and (a != b) Coriolis,
    rotor (i > 0), friction. ``pairs``: :func:`couplings` of the same motion, where at hand.
    """
    th = np.cumsum(r, -1)
    J = r.shape[-1]
    pairs = couplings(r, rd, rdd) if pairs is None else pairs
    cols = [np.cos(th[:, joint:]), np.sin(th[:, joint:]), pairs[:, joint:][:, _pair_columns(joint, J)]]
    if joint > 0:  # the joint's own rotor (armature) inertia; for joint 1 it is th''_1 above
        cols.append(rdd[:, joint:joint + 1])
    cols.append(np.stack([rd[:, joint], np.tanh(rd[:, joint] / COULOMB_SMOOTHING), np.ones(len(r))], axis=-1))
    return np.concatenate(cols, axis=-1)


def torque_spec(channels) -> tuple[str, str] | None:
    """(motion, target) of the torque model a model's raw channels allow, or None (no effort, or no motion):
    the motion from the reference where the model reads one, else from the measured position; the
    target the command where it reads one, else the delivered effort."""
    have = set(channels)
    if "effort" not in have:
        return None
    motion = next((m for m, parts in MOTION_SIGNALS.items() if set(parts) <= have), None)
    return None if motion is None else (motion, "command" if "command" in have else "effort")


def tracks(channels) -> bool:
    """Whether a model's raw channels allow a tracking model (a reference and the position)."""
    return {"reference", "reference_velocity", "position"} <= set(channels)


def residual_channels(channels) -> tuple[str, ...]:
    """The residual channels a robot model appends to ``channels``: the torque residuals, then the
    tracking residual (each only where the signals allow it)."""
    spec = torque_spec(channels)
    torque = () if spec is None else RESIDUAL_CHANNELS if spec[1] == "command" else ("effort_residual",)
    return torque + ((TRACKING_CHANNEL,) if tracks(channels) else ())


def detector_channels(channels) -> tuple[str, ...]:
    """The channels a robot model appends to the raw windows for the health check alone, after
    :func:`residual_channels`: the sensor signature over the window and over ``SIGNATURE_LONG_WINDOWS``,
    and its gain share and reading-offset evidence over the window, where there is a torque model; and where
    its target is the command, the actuator detector over ``ACTUATOR_LONG_WINDOWS``."""
    spec = torque_spec(channels)
    if spec is None:
        return ()
    signature = (SIGNATURE_CHANNEL, SIGNATURE_LONG_CHANNEL, SIGNATURE_GAIN_CHANNEL, SIGNATURE_OFFSET_CHANNEL)
    return signature + ((ACTUATOR_LONG_CHANNEL,) if spec[1] == "command" else ())


def input_channels(channels) -> tuple[str, ...]:
    """The network input of a model of raw ``channels``: those, then its residual channels."""
    return tuple(channels) + residual_channels(channels)


def window_channels(channels) -> tuple[str, ...]:
    """The channels of a model's raw windows: its network input, then the health check's own."""
    return input_channels(channels) + detector_channels(channels)


def _motion(signals: dict[str, np.ndarray], rate_hz: float, motion: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r, rd = (signals[k] for k in MOTION_SIGNALS[motion])
    return r, rd, np.gradient(rd, 1.0 / rate_hz, axis=0)


def _fit_rows(res: Resampled, *signals: np.ndarray) -> np.ndarray:
    """Grid points a fit may use: valid, finite, away from the one-sided differences at the edges."""
    ok = res.valid.all(1)
    for v in signals:
        ok &= np.isfinite(v).all(1)
    ok[[0, -1]] = False
    return ok


def _fit_samples(logs: list[Resampled], motion: str, *targets: str) -> tuple[np.ndarray, ...]:
    """The motion (r, r', r'') and the ``targets`` [N, J] on the grid points of normal logs (one rate) a fit
    may use, every k-th so that at most ``MAX_FIT_ROWS`` remain."""
    rate = logs[0].rate_hz
    parts = []
    for res in logs:
        motion_parts = _motion(res.signals, rate, motion)
        ys = [res.signals[t] for t in targets]
        ok = _fit_rows(res, *ys, motion_parts[0], motion_parts[2])
        parts.append([a[ok] for a in (*motion_parts, *ys)])
    cat = [np.concatenate([p[k] for p in parts]) for k in range(len(parts[0]))]
    keep = slice(None, None, max(1, len(cat[0]) // MAX_FIT_ROWS))
    return tuple(a[keep] for a in cat)


def _ridge_solve(phi: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Least squares of ``y`` on ``phi`` [N, F], the columns standardised and a tiny ridge for conditioning."""
    scale = np.sqrt((phi ** 2).mean(0)) + 1e-12
    a = phi / scale
    gram = a.T @ a
    return np.linalg.solve(gram + RIDGE * np.trace(gram) / len(gram) * np.eye(len(gram)), a.T @ y) / scale


@dataclass
class TorqueModel:
    """Least-squares inverse dynamics of one robot: ``weights[i]`` for joint i's regressors, from the
    ``motion`` signals (reference or measured position) to the ``target`` (command or effort)."""

    weights: list[np.ndarray]
    rate_hz: float
    motion: str = "reference"
    target: str = "command"
    spread: np.ndarray | None = None  # [J] each joint's residual spread on the normal logs it was fitted on

    @property
    def joints(self) -> int:
        return len(self.weights)

    @property
    def has_signature(self) -> bool:
        """Whether the scores of :meth:`signature_scores` make a detector: on one joint the network reads the
        whole arm's residuals itself (and there the ratio's tail varied too much from log to log to set a
        threshold on). The gain share names a reading's fault on any arm (``health.verdicts``)."""
        return self.joints > 1

    @classmethod
    def fit(cls, logs: list[Resampled], motion: str = "reference", target: str = "command") -> "TorqueModel":
        """Fit on normal logs of one robot (all at one rate, with the motion and target signals)."""
        r, rd, rdd, cmd = _fit_samples(logs, motion, target)
        pairs = couplings(r, rd, rdd)
        weights = [_ridge_solve(regressors(r, rd, rdd, i, pairs), cmd[:, i]) for i in range(r.shape[1])]
        model = cls(weights, float(logs[0].rate_hz), motion, target)
        model.spread = (cmd - model._torque(r, rd, rdd)).std(0)
        return model

    @cached_property
    def _dense(self) -> tuple[np.ndarray, ...]:
        """The weights laid out by term for the whole arm (zero where a joint has no such regressor):
        gravity cos, sin [J, a]; couplings [J, a, b, 2]; rotor, viscous, Coulomb, constant [J]."""
        J = self.joints
        cos, sin, pairs = np.zeros((J, J)), np.zeros((J, J)), np.zeros((J, J, J, 2))
        rotor, viscous, coulomb, constant = np.zeros((4, J))
        for i, w in enumerate(self.weights):
            n = J - i
            cos[i, i:], sin[i, i:] = w[:n], w[n:2 * n]
            keep = _pair_columns(i, J)
            block = np.zeros((n, J, 2))
            block[keep] = w[2 * n:2 * n + keep.sum()]
            pairs[i, i:] = block
            rest = w[2 * n + keep.sum():]
            if i > 0:
                rotor[i], rest = rest[0], rest[1:]
            viscous[i], coulomb[i], constant[i] = rest
        return cos, sin, pairs.reshape(J, -1), rotor, viscous, coulomb, constant

    def _torque(self, r: np.ndarray, rd: np.ndarray, rdd: np.ndarray) -> np.ndarray:
        """The model's torque [M, J]: sum(regressors(.., i) @ weights[i]) without building the regressors."""
        cos, sin, pairs, rotor, viscous, coulomb, constant = self._dense
        th = np.cumsum(r, -1)
        return (np.cos(th) @ cos.T + np.sin(th) @ sin.T + couplings(r, rd, rdd).reshape(len(r), -1) @ pairs.T
                + rdd * rotor + rd * viscous + np.tanh(rd / COULOMB_SMOOTHING) * coulomb + constant)

    def predict(self, signals: dict[str, np.ndarray]) -> np.ndarray:
        """The model's torque [M, J] for the reference motion in ``signals``."""
        return self._torque(*_motion(signals, self.rate_hz, self.motion))

    def signature_scores(self, res: Resampled, spans: tuple[int, ...], residual: np.ndarray | None = None
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """([M, J, S], [M, J], [M, J]): how well a position-sensor fault of joint j explains the whole arm's torque
        residual in the window of each of the ``spans`` (samples) ending at each sample, 0 except on the joint
        that explains it best and ``NOT_HELD`` before the log holds the span; and over the first span, that
        joint's gain share (below), ``NOT_POINTED`` elsewhere, and every joint's reading-offset evidence (below).

        A sensor fault hides from the tracking (the controller tracks the faulty reading) and moves the
        arm off its reference: every joint carrying the moved links needs another torque, the faulty
        joint's own no more than the ones below it, so no single joint's residual points at it. An
        offset b or a gain on joint k's reading changes the arm's torques by b dtau/dq_k or by the
        sensitivity to scaling q_k and its derivatives: two signatures [L, J] of the fitted model. Their
        least-squares fit to the window's residuals (each joint's in units of its normal spread, its
        mean left out: an actuator offset's constant is not a sensor fault) explains a sum of squares
        T_k of the window's E; the score is T_k / (E - T_k), explained over unexplained (an F
        statistic). Not T_k alone: a motion faster than the calibration's leaves a model error that
        T_k partly explains, and on development arms its 120-s normal runs reached 4x the threshold
        of T_k set on the calibration, while their ratio stayed below that of the calibration.
        A single fault sits on the joint of the largest T_k. Which of the two faults it is, the gain's
        share says: what the gain's signature alone explains over that and the offset's alone (above 0.5,
        a gain). Whether there is a reading offset at all, the offset's signature alone says, on every
        joint k: its least-squares offset b_k with its standard error s_k (white noise of the window's
        unexplained spread) gives the log-likelihood ratio of an offset of ``TRAINED_READING_OFFSET`` b against
        none, b (|b_k| - b / 2) / s_k^2 (0 before the log holds the window): positive, an offset of that size
        explains the window better than none, and its size how sure that is (a light last link's offset moves
        the arm's torques too little to tell). ``residual`` [M, J]: the target's residual (:meth:`residuals`),
        where it is at hand.
        """
        M, J = len(res.time_ns), self.joints
        scores, gain, evidence = np.zeros((M, J, len(spans))), np.full((M, J), NOT_POINTED), np.zeros((M, J))
        for n, span in enumerate(spans):
            scores[:span - 1, :, n] = NOT_HELD
        held = [(n, span) for n, span in enumerate(spans) if span <= M]
        if not held:
            return scores, gain, evidence
        r, rd, rdd = _motion(res.signals, self.rate_hz, self.motion)
        if residual is None:
            residual = res.signals[self.target] - self._torque(r, rd, rdd)
        spread = np.ones(J) if self.spread is None else self.spread
        z = np.nan_to_num(residual / spread)  # a gap's samples add nothing
        rows = np.r_[np.arange(0, M - 1, max(1, round(self.rate_hz / SIGNATURE_RATE_HZ))), M - 1]
        hi = np.clip(np.searchsorted(rows, np.arange(M), side="right"), 1, len(rows) - 1)
        lo = hi - 1  # each sample's linear interpolation between the coarse rows lo and hi
        frac = ((np.arange(M) - rows[lo]) / (rows[hi] - rows[lo]))[:, None, None]
        r, rd, rdd = r[rows], rd[rows], rdd[rows]
        base = self._torque(r, rd, rdd)
        h = SIGNATURE_STEP

        cz, czz = _cumulative(z), _cumulative(z ** 2)
        sz = {span: _spanned(cz, span) for _, span in held}
        explained = {span: np.zeros((M - span + 1, J)) for _, span in held}  # T_k of each span ending at a sample
        gain_share = np.zeros((M - spans[0] + 1, J))  # over the first span
        offset, offset_energy = np.zeros((2, M - spans[0] + 1, J))  # and the offset alone
        for k in range(J):
            e = np.eye(J)[k]  # joint k's reading: offset (q_k + h), then gain (q_k, q'_k, q''_k times 1 + h)
            coarse = np.stack([self._torque(r + h * e, rd, rdd) - base,
                               self._torque(r * (1 + h * e), rd * (1 + h * e), rdd * (1 + h * e)) - base], -1)
            coarse = np.nan_to_num(coarse / (h * spread[:, None]))
            g = coarse[lo] * (1 - frac) + coarse[hi] * frac  # [M, J, 2]
            o, s = g[..., 0], g[..., 1]  # the offset's and the gain's signature [M, J]
            co, cs = _cumulative(o), _cumulative(s)
            # the products summed over the joints, each span's sums of them centred (each joint's mean left out)
            c_oo, c_os, c_ss, c_oz, c_sz = (_cumulative(_rowdot(x, y)) for x, y in ((o, o), (o, s), (s, s), (o, z),
                                                                                   (s, z)))
            for n, span in held:
                so, ss = _spanned(co, span), _spanned(cs, span)

                def centred(c_xy, sx, sy):
                    return _spanned(c_xy, span) - _rowdot(sx, sy) / span  # noqa: B023 (used at once)

                oo, os_, ss_ = centred(c_oo, so, so), centred(c_os, so, ss), centred(c_ss, ss, ss)
                bo, bs = centred(c_oz, so, sz[span]), centred(c_sz, ss, sz[span])
                ridge = SIGNATURE_RIDGE * (oo + ss_) + 1e-12
                explained[span][:, k] = _explained(oo + ridge, os_, ss_ + ridge, bo, bs)
                if n == 0:
                    alone_o, alone_s = bo ** 2 / (oo + ridge), bs ** 2 / (ss_ + ridge)  # each signature alone
                    gain_share[:, k] = alone_s / (alone_o + alone_s + 1e-300)
                    offset[:, k], offset_energy[:, k] = bo / (oo + ridge), oo + ridge
        for n, span in held:
            energy = (_spanned(czz, span) - sz[span] ** 2 / span).sum(1)  # the span's centred residual energy
            best = explained[span].argmax(1)
            on_best = np.arange(J) == best[:, None]
            ratio = _f_ratio(explained[span][np.arange(len(best)), best], energy)
            scores[span - 1:, :, n] = np.where(on_best, ratio[:, None], 0.0)
            if n == 0:
                gain[span - 1:] = np.where(on_best, gain_share, NOT_POINTED)
                dof = max(1, span * J - J - 1)  # the samples less each joint's mean and the offset
                noise = np.maximum(energy[:, None] - offset ** 2 * offset_energy, 1e-12) / dof  # left by the offset
                b = TRAINED_READING_OFFSET
                evidence[span - 1:] = b * (np.abs(offset) - b / 2) * offset_energy / noise
        return scores, gain, evidence

    def residuals(self, res: Resampled) -> np.ndarray:
        """[M, J, K]: the command (when it is the target) and the delivered effort, each minus the model's torque."""
        model = self.predict(res.signals)
        targets = ("command", "effort") if self.target == "command" else ("effort",)
        return np.stack([res.signals[k] - model for k in targets], axis=-1)

    def to_dict(self) -> dict:
        return {"weights": [w.tolist() for w in self.weights], "rate_hz": self.rate_hz, "motion": self.motion,
                "target": self.target, "spread": None if self.spread is None else self.spread.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> "TorqueModel":
        spread = d.get("spread")  # absent from models saved before the sensor signature
        return cls([np.asarray(w, np.float64) for w in d["weights"]], float(d["rate_hz"]),
                   d.get("motion", "reference"), d.get("target", "command"),
                   None if spread is None else np.asarray(spread, np.float64))


@dataclass
class ActuatorModel:
    """What a healthy joint's effort sensor reads for a command: ``gain * command + rest(motion)``, each joint
    fitted by least squares on a robot's normal logs (the torque model's regressors for ``rest``).

    The detectors and the residual channels compare the effort with the command, which only a simulator
    gives in one unit and frame: a UR's ``/joint_states`` effort is motor current (A) against a
    controller's torque output (N m), a Franka's measured torque carries the gravity its desired torque
    leaves to the robot. :meth:`apply` puts the command in the effort's terms, so an actuator that
    delivers as asked leaves the sensor's noise alone. Where the command already is in those terms (the
    simulated arms), the map is the identity.
    """

    gain: np.ndarray  # [J] effort per unit of command
    rest: TorqueModel  # what the robot adds to the command by itself (gravity, friction), in effort units

    @classmethod
    def fit(cls, logs: list[Resampled], motion: str = "reference") -> "ActuatorModel | None":
        """The gain: the effort's slope on the command (the unit, a transmission); ``rest``: what of the
        effort the motion's regressors then explain (gravity the robot compensates by itself). Not one fit
        of the effort on the command and the regressors together: the command is nearly a function of the
        motion, and that fit's gain came out anywhere from 0.05 to 1.4 on simulated arms (where it is 1).

        A joint keeps the identity unless the map takes ``ACTUATOR_MAP_MIN_SHARE`` off the energy of effort
        minus command: a fit to the sensor's noise alone takes a few tenths of a percent, and would put
        that noise into a command that has none; so does a joint whose command never varies. None where
        every joint keeps it."""
        r, rd, rdd, cmd, effort = _fit_samples(logs, motion, "command", "effort")
        c, e = cmd - cmd.mean(0), effort - effort.mean(0)
        gain = (c * e).sum(0) / np.maximum((c * c).sum(0), 1e-300)
        mapped = c.std(0) > 1e-9 * (1 + np.abs(cmd).max(0))  # a joint never commanded has no gain to fit
        pairs = couplings(r, rd, rdd)
        weights = []
        for i in range(r.shape[1]):
            phi = regressors(r, rd, rdd, i, pairs)
            y = effort[:, i] - gain[i] * cmd[:, i]
            w = _ridge_solve(phi, y)
            left = y - phi @ w
            mapped[i] &= left @ left < (1 - ACTUATOR_MAP_MIN_SHARE) * np.sum((effort[:, i] - cmd[:, i]) ** 2)
            if not mapped[i]:
                gain[i], w = 1.0, np.zeros_like(w)
            weights.append(w)
        if not mapped.any():
            return None
        return cls(gain, TorqueModel(weights, float(logs[0].rate_hz), motion, "effort"))

    def apply(self, res: Resampled) -> Resampled:
        """``res`` with its command replaced by the effort a healthy actuator delivers for it."""
        command = self.gain * res.signals["command"] + self.rest.predict(res.signals)
        return replace(res, signals={**res.signals, "command": command})

    def to_dict(self) -> dict:
        return {"gain": self.gain.tolist(), "rest": self.rest.to_dict()}

    @classmethod
    def from_dict(cls, d: dict) -> "ActuatorModel":
        return cls(np.asarray(d["gain"], np.float64), TorqueModel.from_dict(d["rest"]))


@dataclass
class TrackingModel:
    """Each joint's position from its own reference: ``weights[j] . [r, r', r'', 1]`` (lag, gain, offset)."""

    weights: np.ndarray  # [J, 4]
    rate_hz: float

    @staticmethod
    def _features(signals: dict[str, np.ndarray], rate_hz: float) -> np.ndarray:
        r, rd, rdd = _motion(signals, rate_hz, "reference")
        return np.stack([r, rd, rdd, np.ones_like(r)], axis=-1)  # [M, J, 4]

    @classmethod
    def fit(cls, logs: list[Resampled]) -> "TrackingModel":
        rate = logs[0].rate_hz
        phi, pos = [], []
        for res in logs:
            f = cls._features(res.signals, rate)
            ok = _fit_rows(res, res.signals["position"], f.reshape(len(f), -1))
            phi.append(f[ok])
            pos.append(res.signals["position"][ok])
        phi, pos = np.concatenate(phi), np.concatenate(pos)
        keep = slice(None, None, max(1, len(phi) // MAX_FIT_ROWS))
        phi, pos = phi[keep], pos[keep]
        return cls(np.stack([_ridge_solve(phi[:, j], pos[:, j]) for j in range(phi.shape[1])]), float(rate))

    def residuals(self, res: Resampled) -> np.ndarray:
        """[M, J, 1]: the position minus what the reference says it should be."""
        model = np.einsum("mjf,jf->mj", self._features(res.signals, self.rate_hz), self.weights)
        return (res.signals["position"] - model)[..., None]

    def to_dict(self) -> dict:
        return {"weights": self.weights.tolist(), "rate_hz": self.rate_hz}

    @classmethod
    def from_dict(cls, d: dict) -> "TrackingModel":
        return cls(np.asarray(d["weights"], np.float64), float(d["rate_hz"]))


@dataclass
class RobotModel:
    """A robot's normal motion and torque, fitted on its normal logs (each part None where the signals lack).
    Its logs are read through :meth:`prepare` first (the actuator map, where they have a command)."""

    torque: TorqueModel | None
    tracking: TrackingModel | None
    actuator: ActuatorModel | None = None  # None: the command taken as logged (and models saved before it)

    @classmethod
    def fit(cls, logs: list[Resampled], channels, like: "RobotModel | None" = None) -> "RobotModel":
        """``like``: a model of the same robot whose actuator map to keep instead of fitting one."""
        spec = torque_spec(channels)
        if like is not None:
            actuator = like.actuator
        else:
            actuator = ActuatorModel.fit(logs, spec[0]) if spec and spec[1] == "command" else None
        model = cls(None, None, actuator)
        logs = [model.prepare(res) for res in logs]
        model.torque = None if spec is None else TorqueModel.fit(logs, *spec)
        model.tracking = TrackingModel.fit(logs) if tracks(channels) else None
        return model

    def prepare(self, res: Resampled) -> Resampled:
        """The log as this robot model reads it: the command in the effort's terms (:class:`ActuatorModel`)."""
        return res if self.actuator is None else self.actuator.apply(res)

    @property
    def joints(self) -> int:
        return self.torque.joints if self.torque else len(self.tracking.weights)

    def residuals(self, res: Resampled, window: int) -> np.ndarray:
        """[M, J, K] of a log read through :meth:`prepare`: the torque residuals, then the tracking residual
        (:func:`residual_channels`), then the sensor signature of the window of ``window`` samples ending at
        each sample and of ``SIGNATURE_LONG_WINDOWS`` of them, and the window's gain share and reading-offset
        evidence; and the actuator detector over ``ACTUATOR_LONG_WINDOWS`` windows (:func:`detector_channels`)."""
        parts = [m.residuals(res) for m in (self.torque, self.tracking) if m is not None]
        if self.torque is not None:  # its target's residual is the first torque residual
            spans = (window, SIGNATURE_LONG_WINDOWS * window)
            scores, gain, evidence = self.torque.signature_scores(res, spans, parts[0][..., 0])
            # A span of several windows across a gap reads the interpolation there (the actuator's called the
            # 6 s after a normal log's hole a stuck actuator): no say until the log holds it again, as at the
            # log's start. (A window touching a gap gets no verdict at all.) The signature is the whole arm's.
            gapped = _touches_gap(res.valid, spans[1])
            scores[gapped.any(1), :, 1] = NOT_HELD
            parts += [scores, gain[..., None], evidence[..., None]]
            if self.torque.target == "command":
                actuator = actuator_span_scores(res.signals["effort"], res.signals["command"],
                                                ACTUATOR_LONG_WINDOWS * window)
                actuator[_touches_gap(res.valid, ACTUATOR_LONG_WINDOWS * window)] = NOT_HELD
                parts.append(actuator[..., None])
        return np.concatenate(parts, axis=-1)

    def to_dict(self) -> dict:
        return {"torque": self.torque and self.torque.to_dict(), "tracking": self.tracking and self.tracking.to_dict(),
                "actuator": self.actuator and self.actuator.to_dict()}

    @classmethod
    def from_dict(cls, d: dict) -> "RobotModel":
        return cls(d["torque"] and TorqueModel.from_dict(d["torque"]),
                   d["tracking"] and TrackingModel.from_dict(d["tracking"]),
                   d.get("actuator") and ActuatorModel.from_dict(d["actuator"]))


@dataclass
class Normalizer:
    """Per-channel standardisation against *normal* behaviour, fitted on training windows only.

    Mean and spread come from the windows labelled normal (all of them when there are none),
    and the standardised values z pass through ``k asinh(z / k)``: deviations up to about k
    normal spreads stay linear, while a stuck actuator's 60 N m is compressed to a logarithm
    instead of setting the scale and flattening a sensor offset's 0.4 N m.
    """

    mean: np.ndarray  # [C]
    std: np.ndarray  # [C]
    compress: float = COMPRESS  # k; 0 for plain standardisation

    @classmethod
    def fit(cls, x: np.ndarray, y: np.ndarray | None = None) -> "Normalizer":
        """``x``: [N, C, L] training windows; ``y``: their classes (to find the normal ones)."""
        if y is not None and np.any(y == NORMAL_CLASS):
            x = x[y == NORMAL_CLASS]
        x64 = x.astype(np.float64)
        mean = x64.mean(axis=(0, 2))
        std = x64.std(axis=(0, 2))
        return cls(mean.astype(np.float32), np.where(std > 1e-9, std, 1.0).astype(np.float32))

    def with_robot(self, robot: "Normalizer", channels) -> "Normalizer":
        """This normaliser with the robot-dependent channels' statistics taken from ``robot``."""
        take = np.array([c in ROBOT_SCALED for c in channels])
        return Normalizer(np.where(take, robot.mean, self.mean), np.where(take, robot.std, self.std), self.compress)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        z = (x - self.mean[None, :, None]) / self.std[None, :, None]
        k = self.compress
        return (k * np.arcsinh(z / k) if k else z).astype(np.float32)

    def to_dict(self) -> dict:
        return {"mean": self.mean.tolist(), "std": self.std.tolist(), "compress": self.compress}

    @classmethod
    def from_dict(cls, d: dict) -> "Normalizer":
        return cls(np.asarray(d["mean"], np.float32), np.asarray(d["std"], np.float32), float(d["compress"]))


@dataclass
class Preprocessor:
    """A robot's normal part: its robot model (log level: the residual channels) and the normalisation
    (window level)."""

    channels: tuple[str, ...]  # the raw channels windows are cut from
    robot: RobotModel | None  # None: no residual channels (the fused input), or not fitted to one robot yet
    normalizer: Normalizer

    @staticmethod
    def uses_robot_model(channels) -> bool:
        return bool(residual_channels(channels))

    @property
    def input_channels(self) -> tuple[str, ...]:
        """The network's input channels."""
        return input_channels(self.channels)

    @property
    def window_channels(self) -> tuple[str, ...]:
        """The channels of the raw windows: the network's, then the health check's own."""
        return window_channels(self.channels)

    @property
    def residual_indices(self) -> tuple[int, ...]:
        """Where the residual channels are in the network input."""
        return tuple(range(len(self.channels), len(self.input_channels)))

    def prepare(self, res: Resampled) -> Resampled:
        """The log as the model reads it (its robot model's :meth:`RobotModel.prepare`), before windowing."""
        if not self.uses_robot_model(self.channels):
            return res
        self._check(res)
        return self.robot.prepare(res)

    def extra(self, res: Resampled, window: int) -> np.ndarray | None:
        """The channels computed on the grid of a log read through :meth:`prepare` and appended to the raw
        ones (the residuals)."""
        if not self.uses_robot_model(self.channels):
            return None
        self._check(res)
        return self.robot.residuals(res, window)

    def _check(self, res: Resampled) -> None:
        """That the robot model can read the log: the signals it needs, a robot model of as many joints."""
        spec = torque_spec(self.channels)
        needs = (*MOTION_SIGNALS[spec[0]], spec[1], "effort") if spec else ()
        needs += MOTION_SIGNALS["reference"] + ("position",) if tracks(self.channels) else ()
        missing = [k for k in dict.fromkeys(needs) if k not in res.signals]
        if missing:
            raise LogError(f"the model's robot model needs {', '.join(missing)}, which this log lacks; name the "
                           "reference topic with --reference-topic")
        if self.robot is None or self.robot.joints != len(res.names):
            have = "no robot model" if self.robot is None else f"a robot model of a {self.robot.joints}-joint arm"
            raise ValueError(f"the model has {have}; this log's arm has {len(res.names)} joint(s): calibrate the "
                             "model on this robot's normal logs first (jointdiag calibrate)")

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Raw windows [N, C', L] with the extra channels -> network input."""
        return self.normalizer(x[:, :len(self.input_channels)])

    def detectors(self, x: np.ndarray, source_steps=1) -> dict[str, np.ndarray]:
        """The health check's own detectors [N] of raw windows [N, C', L], where the model has them
        (``source_steps``, one or [N]: the grid samples per sample of each window's log, ``Resampled.source_step``):
        ``"sensor"`` and ``"sensor_long"``, the sensor signature over the window and over
        ``SIGNATURE_LONG_WINDOWS`` windows (their values at the windows' last sample; ``NOT_HELD`` before a
        log holds the span), ``"actuator"``, :func:`actuator_scores` of the windows' actuator residual and
        command (a model that reads both, with a robot model), ``"actuator_long"``, the same over
        ``ACTUATOR_LONG_WINDOWS`` windows (its value at the last sample, ``NOT_HELD`` before the log holds the
        span), and ``"noise"``,
        :func:`reading_noise_scores` of the position reading (any model that reads it)."""
        out = {}
        if "position" in self.channels:
            position, steps = x[:, self.channels.index("position")], np.broadcast_to(source_steps, (len(x),))
            out["noise"] = np.zeros(len(x))
            for step in np.unique(steps):
                rows = steps == step
                out["noise"][rows] = reading_noise_scores(position if rows.all() else position[rows], int(step))
        if self._carries_signature and self.robot.torque.has_signature:
            for key, channel in (("sensor", SIGNATURE_CHANNEL), ("sensor_long", SIGNATURE_LONG_CHANNEL)):
                out[key] = x[:, self.window_channels.index(channel), -1].astype(np.float64)
        if set(ACTUATOR_SIGNALS) <= set(self.channels) and self.robot is not None:
            out["actuator"] = actuator_scores(*(x[:, self.channels.index(k)] for k in ACTUATOR_SIGNALS))
            if ACTUATOR_LONG_CHANNEL in self.window_channels:
                out["actuator_long"] = x[:, self.window_channels.index(ACTUATOR_LONG_CHANNEL), -1].astype(np.float64)
        return out

    def actuator_misfit(self, x: np.ndarray, classes) -> np.ndarray | None:
        """[N]: :func:`actuator_misfits` of raw windows [N, C', L] to the class named for each (or one for all); None
        without a command and an effort (and a robot model: the command in the effort's terms)."""
        if not set(ACTUATOR_SIGNALS) <= set(self.channels) or self.robot is None:
            return None
        return actuator_misfits(*(x[:, self.channels.index(k)] for k in ACTUATOR_SIGNALS),
                                np.broadcast_to(classes, (len(x),)))

    @property
    def _carries_signature(self) -> bool:
        """Whether the raw windows carry the sensor signature's channels (a torque model of the robot)."""
        return SIGNATURE_CHANNEL in self.window_channels and self.robot is not None

    def gain_share(self, x: np.ndarray) -> np.ndarray | None:
        """[N]: the sensor signature's gain share over each raw window (its value at the last sample;
        ``NOT_POINTED`` on the joints it does not point at, and on one joint where it explains less than
        ``SPLIT_EXPLAINED``); None where the model has no signature."""
        if not self._carries_signature:
            return None
        share = x[:, self.window_channels.index(SIGNATURE_GAIN_CHANNEL), -1].astype(np.float64)
        if not self.robot.torque.has_signature:
            share[x[:, self.window_channels.index(SIGNATURE_CHANNEL), -1] <= SPLIT_EXPLAINED] = NOT_POINTED
        return share

    def offset_evidence(self, x: np.ndarray) -> np.ndarray | None:
        """[N]: the evidence for a reading offset on each raw window's joint over the window (its value at the
        last sample, :meth:`TorqueModel.signature_scores`); None where the model has no signature."""
        if not self._carries_signature:
            return None
        return x[:, self.window_channels.index(SIGNATURE_OFFSET_CHANNEL), -1].astype(np.float64)

    def frozen_scores(self, x: np.ndarray) -> np.ndarray | None:
        """[N]: how far each raw window's reference moves over the window's last ``ONSET_TAIL`` where its
        position reading stays exactly the same there, in ``FROZEN_MOTION_RAD`` (0 where the reading changes):
        above 1 a stuck or dead encoder, not a joint at rest; None without both. The tail, not the window:
        across the onset of a stuck reading the window holds the motion it read before, while the arm already
        shakes from it."""
        if not {"position", "reference"} <= set(self.channels):
            return None
        tail = -max(2, round(ONSET_TAIL * x.shape[-1]))
        position, reference = (x[:, self.channels.index(k), tail:].astype(np.float64)
                               for k in ("position", "reference"))
        return np.where(np.ptp(position, axis=1) == 0, np.ptp(reference, axis=1) / FROZEN_MOTION_RAD, 0.0)

    def no_torque(self, x: np.ndarray) -> np.ndarray | None:
        """[N]: whether each raw window's effort is zero over the window's last ``ONSET_TAIL``: its mean
        within ``ZERO_TORQUE_SE`` standard errors of 0 (its own noise) or within ``ZERO_TORQUE_SHARE`` of the
        robot's normal effort spread (a sensor's offset, filtered noise whose samples are not independent):
        an actuator that delivers nothing now; None without effort. The tail, not the window: a window
        across the onset of a broken actuator holds the torque it delivered before."""
        if "effort" not in self.channels:
            return None
        k = self.channels.index("effort")
        effort = x[:, k, -max(2, round(ONSET_TAIL * x.shape[-1])):].astype(np.float64)
        floor = np.maximum(ZERO_TORQUE_SE * effort.std(1) / np.sqrt(effort.shape[1]),
                           ZERO_TORQUE_SHARE * float(self.normalizer.std[k]))
        return np.abs(effort.mean(1)) <= floor

    def to_dict(self) -> dict:
        return {"channels": list(self.channels), "robot": self.robot and self.robot.to_dict(),
                "normalizer": self.normalizer.to_dict()}

    @classmethod
    def from_dict(cls, d: dict) -> "Preprocessor":
        return cls(tuple(d["channels"]), d["robot"] and RobotModel.from_dict(d["robot"]),
                   Normalizer.from_dict(d["normalizer"]))
