"""Health first, then the fault's name, or "unknown fault".

Both live in the network's last feature space (``HEALTH_VIEW``: the last residual block, each
channel's mean and maximum over the window), where the network has learnt what tells the
classes apart:

- ``HealthModel``: how far a window is from the robot's *normal* windows, by two detectors (up to
  four: the sensor signature on an arm of several joints, the actuator detector where the logs give a
  command) and the reading's noise (below): the Mahalanobis distance to their
  Gaussian in the feature view (mean and a shrunk covariance; squared and divided by the
  dimension), and the largest residual
  of the robot model in the window, per residual channel (``preprocess.residual_channels``, as the
  network reads them: a frozen or offset reading shows there from its first sample, before it
  moves the features). The features' threshold is set on held-out normal windows for a tenth of
  the false-alarm rate the user chooses (``FEATURE_SHARE``), each residual channel's for its share
  of the rest: the tail above their 90th percentile is fitted by an exponential (peaks over a
  threshold) and extrapolated to the rate. A third detector, where the robot has a torque model,
  is the sensor signature (``preprocess.TorqueModel.signature_scores``): the whole arm's torque
  residuals read as a position-sensor fault of one joint, which the network, reading one joint at
  a time, cannot see on a multi-joint arm; over the window and, with a threshold of its own, over
  ``SIGNATURE_LONG_WINDOWS`` of them (a small lasting fault's evidence adds up), each sharing the
  residuals' part of the rate, its tail fitted by a generalised Pareto law (a ratio's tail is
  heavier than exponential). Another, where
  the logs give a command beside the effort, is the actuator detector (``preprocess.actuator_scores``):
  the part of a joint's effort minus command that an offset and a gain explain over a window and,
  with a threshold of its own, over ``ACTUATOR_LONG_WINDOWS`` of them, a joint's own detector like
  the residuals; where it flags a window the fault is the actuator fault (``ACTUATOR_CLASSES``) whose
  delivery fits the effort best (``preprocess.DELIVERY``, by the misfit below), a known fault however
  its features read. The last, on any model that reads the position, is the reading's noise
  (``preprocess.reading_noise_scores``: its noisiest span against the whole window), a joint's own
  detector too; none of the ten changes a reading's noise, so where it flags a window the fault is
  unknown (bursts of noise on a sensor). The health
  score is the largest of the scores over their thresholds, so a window is a fault above 1. It is
  fitted at training (on the training arms' normal windows) and again by calibration on the
  robot's own.
- ``KnownFaults``: one Gaussian per class with a shared covariance, fitted at training; a
  window that the health check calls a fault but that is farther from the fault class the
  network names than that class's own validation windows get (their 99.5th percentile) is an
  **unknown fault**; so is a window named an actuator fault whose effort is unlike what that fault
  delivers for its command (``preprocess.actuator_misfits``: a dead zone, a gain of 0.5), beyond what
  the held-out normal windows' misfit to a healthy actuator reaches at the false alarms' rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from replay import FAULTS, N_CLASSES, NORMAL_CLASS, class_index

from .kinds import DEFAULT_FALSE_ALARMS_PER_HOUR
from .preprocess import ACTUATOR_LONG_WINDOWS, DELIVERY

HEALTH_VIEW_ORDER = ("block8", "lstm", "hidden", "input")  # the last feature view each model kind has
TAIL_QUANTILE = 0.90  # the exponential tail is fitted above this quantile of held-out normal scores
KNOWN_QUANTILE = 0.995  # a class's own windows are within this quantile of their distance to it
MAX_FIT_WINDOWS = 4000  # windows a Gaussian is fitted on
ISOLATION = 0.5  # a flagged joint scoring below this share of its arm's worst joint at that time is coupling
# The features' share of the false-alarm rate; the residual channels share the rest. The features move
# with the trajectory (another day's motion reads as less normal), the residuals are fitted physics, and
# on the teleop rig they flagged every fault of the reading no later than the features did.
FEATURE_SHARE = 0.1
MIN_TAIL_WINDOWS = 100  # held-out windows a detector's threshold is fitted on, at least (10 in its tail)
SHRINKAGE = 0.1  # covariance shrinkage towards its mean variance: ~300 dimensions from a few thousand windows
# The classes whose actuator does not deliver what it is asked: the only ones the actuator detector reads.
ACTUATOR_CLASSES = np.array([f.rho != 1.0 or f.f_a != 0.0 or f.dead_zone != 0.0 for f in FAULTS])
# The sensor score above which a window named an actuator offset is both offsets. It names a fault already
# flagged, so it need not clear the false-alarm threshold (1): on the development arms the actuator offsets'
# own windows scored ~0 there (90 % below 0.03) and half of both offsets' windows below 1; at 0.5 the
# 3-joint arms' F5 went from 85 / 68 % to 93 / 90 % (F1 97 / 94 % -> 97 / 87 %).
BOTH_OFFSETS_LEVEL = 0.5
# Over that, a window named both offsets (F5, by the network or the sensor score) is the actuator's offset alone (F1)
# where the reading-offset evidence is sure there is no reading offset: below minus this
# (preprocess.SIGNATURE_OFFSET_CHANNEL, the log-likelihood ratio of F5's reading offset against none). The network
# reads one joint, and the sensor score may be the arm's echo of the actuator's offset. On the multi-joint
# development arms (the transfer bench's models, seeds 81,000 and 90,000, 2 arms each of 3 and 6 joints) the F1
# windows' evidence was below -378 in 95 % of them on three of the four sets, F5's above +23 in 95 %: F1 went
# 72 -> 98 % and 35 -> 77 % (3 joints), 64 -> 88 % and 37 -> 41 % (6 joints), F5 the same (99, 100, 79, 49 %),
# accuracy +1.0, +1.6, +0.4 and +0.1 points; 10 to 300 instead: the same to 0.03 points. Not the other way (an F1
# named F5 where the evidence is for the offset): after an actuator offset's onset the arm's jolt reads as a
# reading offset for a few windows (up to +115), and that delayed 3 of the 8 F1 onsets of the 3-joint arms by
# 0.6-1.7 s; one-sided, 5 of the 16 F1 onsets of the 3- and 6-joint arms came 0.9-2.3 s sooner, no onset later.
# The ratio assumes white noise, which the residuals are not, and so overstates the odds: hence a level far above a
# statistician's.
OFFSET_SURE = 100.0
ACTUATOR_OFFSET, ACTUATOR_STUCK, ACTUATOR_BROKEN, BOTH_OFFSETS, SENSOR_OFFSET, SENSOR_GAIN = map(
    class_index, ("F1", "F3", "F4", "F5", "F6", "F7"))
# A reading's offset or gain, where the sensor signature points at the joint: a gain where the gain's signature
# alone explains more of the arm's residuals than the offset's alone (preprocess.TorqueModel.signature_scores).
# The network, reading one joint, named the two apart in 70-90 % of such windows on the multi-joint development
# arms (seeds 80,000 and 90,000), the split in 98-100 % (at 0.3 or 0.7 instead of the even split: 53-100 %).
READING_GAIN_SHARE = 0.5
# Where the signature is no detector (one joint: the network reads the joint's whole residual itself) the split
# names the two only where the network is unsure between them, its odds of one below this to the other's rest.
# On the seven 1-joint development arms the network was right in 94-100 % of the windows it named either; of the
# windows where the split disagreed, the split was right in all 41 where the network's odds were below 9:1 and
# in 6 of the 37 where they were above (applied everywhere the split cost one arm 0.6 points; here +0 to +1.0).
NETWORK_UNSURE = 0.9
# The classes of a reading that no longer moves (F8 stuck, F9 zero): a frozen reading is one of them.
FROZEN_CLASSES = np.array([f.lam == 0.0 for f in FAULTS])
# The classes the sensor signature models: a reading offset or scaled that still moves (F5, F6, F7).
SIGNATURE_CLASSES = np.array([(f.f_b != 0.0 or f.lam != 1.0) and f.lam != 0.0 for f in FAULTS] + [False])
# In the isolation the sensor signature points at a reading among joints that are all named a reading's fault from
# this share of its threshold on (it decides between faults already flagged, so it need not clear it): on the 3-joint
# development arms (seeds 81,000 and 90,000) the joint it pointed at was the faulty one in all 35 such arm-windows
# from 0.25 up and in 30 of the 44 below.
POINTED_LEVEL = 0.25


def health_view(features: dict[str, np.ndarray]) -> np.ndarray:
    for view in HEALTH_VIEW_ORDER:
        if view in features:
            return features[view]
    raise ValueError(f"no health view among the model's features {sorted(features)}")


@dataclass
class Gaussian:
    mean: np.ndarray  # [D] (or [K, D] for one mean per class)
    precision: np.ndarray  # [D, D]

    @classmethod
    def fit(cls, f: np.ndarray, groups: np.ndarray | None = None) -> "Gaussian":
        """One Gaussian of ``f`` [N, D], or one per group with a shared covariance."""
        f = f.astype(np.float64)
        if groups is None:
            mean = f.mean(0)
            centred = f - mean
        else:
            mean = np.stack([f[groups == g].mean(0) if np.any(groups == g) else np.full(f.shape[1], np.nan)
                             for g in range(N_CLASSES)])
            centred = f - mean[groups]
        cov = centred.T @ centred / max(1, len(f) - 1)
        cov = (1 - SHRINKAGE) * cov + SHRINKAGE * np.trace(cov) / len(cov) * np.eye(len(cov))
        return cls(mean.astype(np.float32), np.linalg.inv(cov + 1e-9 * np.eye(len(cov))).astype(np.float32))

    def score(self, f: np.ndarray, mean: np.ndarray | None = None) -> np.ndarray:
        """Squared Mahalanobis distance over the dimension, to ``mean`` (default: the one mean)."""
        d = f.astype(np.float32) - (self.mean if mean is None else mean)
        return ((d @ self.precision) * d).sum(-1) / d.shape[-1]


def _sample(n: int, k: int = MAX_FIT_WINDOWS, seed: int = 0) -> np.ndarray:
    return np.sort(np.random.default_rng(seed).choice(n, k, replace=False)) if n > k else np.arange(n)


def out_of_group_scores(f: np.ndarray, groups: np.ndarray) -> np.ndarray:
    """Each window's score under the normal Gaussian of the *other* groups' windows (logs): how far a
    new log's normal windows fall, which a time split of the same logs underestimates."""
    scores = np.empty(len(f), np.float32)
    for g in np.unique(groups):
        mine = groups == g
        others = np.flatnonzero(~mine)
        scores[mine] = Gaussian.fit(f[others[_sample(len(others))]]).score(f[mine])
    return scores


def tail_threshold(scores: np.ndarray, p_window: float, heavy: bool = False) -> tuple[float, dict]:
    """The score exceeded by a normal window with probability ``p_window``: an exponential fit of the tail,
    or with ``heavy`` a generalised Pareto one (its shape by the method of moments, at least 0)."""
    scores = np.sort(np.asarray(scores, np.float64))
    u = float(np.quantile(scores, TAIL_QUANTILE))
    excess = scores[scores > u] - u
    beta = float(excess.mean()) if len(excess) else 1e-6
    shape = 0.0
    if heavy and len(excess) > 1:
        shape = max(0.0, 0.5 * (1 - beta ** 2 / max(float(excess.var()), 1e-12)))
        beta = 0.5 * beta * (beta ** 2 / max(float(excess.var()), 1e-12) + 1)
    p_u = 1 - TAIL_QUANTILE
    if p_window >= p_u:
        t = float(np.quantile(scores, 1 - p_window))
    elif shape > 0:
        t = u + beta / shape * ((p_u / p_window) ** shape - 1)
    else:
        t = u + beta * math.log(p_u / p_window)
    return t, {"tail_from": u, "tail_scale": beta, "tail_shape": shape, "held_out_windows": int(len(scores)),
               "held_out_above": int((scores > t).sum())}


def misfit_white_level(p_window: float) -> float:
    """The actuator misfit white noise exceeds with probability ``p_window`` (chi-square of two degrees of freedom)."""
    return -2.0 * math.log(p_window)


def windows_per_hour(rate_hz: float, stride: int) -> float:
    return 3600.0 * rate_hz / stride


def largest_residuals(x_in: np.ndarray, channels: tuple[int, ...]) -> np.ndarray:
    """[N, K]: the largest residual of each network-input window [N, C, L] in each of ``channels``, over time."""
    return np.abs(x_in[:, list(channels), :]).max(axis=2)


@dataclass
class HealthModel:
    """The robot's normal windows in the health view and its residuals, and the thresholds of a fault."""

    normal: Gaussian
    feature_threshold: float
    false_alarms_per_hour: float
    report: dict
    residual_channels: tuple[int, ...] = ()  # the residual channels' indices in the network input
    residual_thresholds: tuple[float, ...] = ()  # one a residual channel (their tails differ: torque, tracking)
    signature_threshold: float | None = None  # of the sensor signature; None: no such detector
    actuator_threshold: float | None = None  # of the actuator detector (preprocess.actuator_scores); None: none
    signature_long_threshold: float | None = None  # of the signature over SIGNATURE_LONG_WINDOWS; None: none
    actuator_long_threshold: float | None = None  # of the actuator detector over ACTUATOR_LONG_WINDOWS; None: none
    actuator_misfit_threshold: float | None = None  # above it an actuator fault's name is unknown (no detector); None
    noise_threshold: float | None = None  # of the reading's noise (preprocess.reading_noise_scores); None: none

    threshold = 1.0  # of the health score: each detector's score over its own threshold

    @classmethod
    def fit(cls, f_fit: np.ndarray, f_held_out: np.ndarray, rate_hz: float, stride: int,
            false_alarms_per_hour: float = DEFAULT_FALSE_ALARMS_PER_HOUR, x_held_out: np.ndarray | None = None,
            residual_channels: tuple[int, ...] = (), feature_scores: np.ndarray | None = None,
            detectors_held_out: dict[str, np.ndarray] | None = None,
            misfit_held_out: np.ndarray | None = None) -> "HealthModel":
        """Gaussian on ``f_fit``, thresholds on ``f_held_out`` and ``x_held_out`` (normal windows' features and
        network input; the residual detector only with ``residual_channels``) and ``detectors_held_out`` (normal
        windows' sensor signatures over both spans and actuator detector, :meth:`Preprocessor.detectors`, not
        necessarily the same windows). ``feature_scores``: held-out feature scores to set the features'
        threshold on instead (:func:`out_of_group_scores`). ``misfit_held_out``: normal windows' misfit to a healthy
        actuator (:meth:`Preprocessor.actuator_misfit`), the level of an actuator fault's name."""
        normal = Gaussian.fit(f_fit[_sample(len(f_fit))])
        p = false_alarms_per_hour / windows_per_hour(rate_hz, stride)
        residual_channels = tuple(residual_channels) if x_held_out is not None else ()
        # The features take their share of the rate and the physics detectors (residual channels, signature,
        # actuator) share the rest, so the union of all the detectors stays within the rate.
        residuals = [*largest_residuals(x_held_out, residual_channels).T] if residual_channels else []
        detectors = {}
        for name, held_out in (detectors_held_out or {}).items():
            held_out = np.asarray(held_out, np.float64)
            held_out = held_out[held_out >= 0]  # where the log held the detector's span (not NOT_HELD)
            if len(held_out) >= MIN_TAIL_WINDOWS:  # else no such detector: too few windows to set it on
                detectors[name] = held_out
        physics = len(residuals) + len(detectors)
        p_features = p * FEATURE_SHARE if physics else p
        p_physics = p * (1 - FEATURE_SHARE) / max(1, physics)
        held = normal.score(f_held_out) if feature_scores is None else feature_scores
        threshold, report = tail_threshold(held, p_features)
        report = {"features": report, "p_window": p, "residuals": []}
        thresholds = []
        for largest in residuals:
            t, rep = tail_threshold(largest, p_physics)
            thresholds.append(float(t))
            report["residuals"].append(rep)
        ratios = {}  # ratios of energies: their tails are heavier than exponential
        for name, held_out in detectors.items():
            ratios[name], report[name] = tail_threshold(held_out, p_physics, heavy=True)
        if "actuator" in ratios and "actuator_long" in ratios:
            # On white noise the longer span's ratio is the window's over its length in windows; a lower threshold is
            # the held-out windows' luck or a model error that adds up over the span, not a sharper detector (a UR's
            # actuator map, calibrated on three bags, set it at half of this and flagged a normal bag's shoulder).
            floor = ratios["actuator"] / ACTUATOR_LONG_WINDOWS
            report["actuator_long"]["white_noise_floor"] = floor
            ratios["actuator_long"] = max(ratios["actuator_long"], floor)
        misfit_threshold = None
        if misfit_held_out is not None and len(misfit_held_out) >= MIN_TAIL_WINDOWS:
            # A known actuator fault's window is called unknown as rarely as a normal window a fault: the level is set
            # on held-out normal windows' misfit to a healthy actuator (measured as a fault's to its delivery) for the
            # false alarms' rate a window, and no lower than white noise's (chi-square of two degrees of freedom).
            t, report["actuator_misfit"] = tail_threshold(misfit_held_out, p, heavy=True)
            misfit_threshold = max(t, misfit_white_level(p))
        return cls(normal, threshold, false_alarms_per_hour, report, residual_channels, tuple(thresholds),
                   ratios.get("sensor"), ratios.get("actuator"), ratios.get("sensor_long"), ratios.get("actuator_long"),
                   misfit_threshold, ratios.get("noise"))

    def score(self, f: np.ndarray, x_in: np.ndarray | None = None, detectors: dict[str, np.ndarray] | None = None,
              groups: np.ndarray | None = None, beyond: np.ndarray | None = None,
              frozen: np.ndarray | None = None) -> np.ndarray:
        """The health score of windows (features ``f``, network input ``x_in``, ``detectors``:
        :meth:`Preprocessor.detectors`): a fault above 1. ``frozen``: :meth:`Preprocessor.frozen_scores`, a
        joint's own detector whose threshold is no fit but an encoder's resolution (a reading that stays exactly
        the same while its reference moves is stuck or dead). Where ``beyond`` [N] (the window's reference
        leaves the calibration's motion, :func:`envelope.windows_beyond`) the features do not count,
        nor do they silence the signature (below) there: they read the new motion, not a fault.

        With ``groups`` (the joints of one arm at one time) the sensor signature speaks only where
        every joint's own detectors (features, residuals, actuator) are silent: a sensor fault hides
        from them, while an actuator fault or a frozen reading shows there first, and its
        disturbance of the whole arm's torques would read as a sensor fault of another joint (where
        only the network's normal and its own features or residuals speak on the flagged joints,
        :func:`verdicts` gives the signature its say back).
        """
        s = self.normal.score(f) / self.feature_threshold
        if beyond is not None:
            s = np.where(beyond, 0.0, s)
        if self.residual_channels and x_in is not None:
            r = largest_residuals(x_in, self.residual_channels) / np.asarray(self.residual_thresholds)
            s = np.maximum(s, r.max(axis=1))
        for own in (self.actuator_score(detectors), self.noise_score(detectors), frozen):
            if own is not None:
                s = np.maximum(s, own)
        sig = self.sensor_score(detectors, groups)
        if sig is None:
            return s
        if groups is not None:
            _, inv = np.unique(groups, return_inverse=True)
            sig = np.where(_in_group(inv, s > self.threshold), 0.0, sig)
        return np.maximum(s, sig)

    def actuator_score(self, detectors: dict[str, np.ndarray] | None) -> np.ndarray | None:
        """The actuator detector over its threshold (the effort unlike the command above 1), or None: the larger of
        the window's and the longer span's, each over its own (a model fitted before the longer span has only the
        window's)."""
        return _larger_over_thresholds(detectors, (("actuator", self.actuator_threshold),
                                                   ("actuator_long", self.actuator_long_threshold)))

    def noise_score(self, detectors: dict[str, np.ndarray] | None) -> np.ndarray | None:
        """The reading's noise over its threshold (bursts of noise on the joint's sensor above 1), or None."""
        return _larger_over_thresholds(detectors, (("noise", self.noise_threshold),))

    def sensor_score(self, detectors: dict[str, np.ndarray] | None, groups: np.ndarray | None = None
                     ) -> np.ndarray | None:
        """The sensor signature over its threshold (a position-sensor fault of the joint above 1), or None: the
        larger of the window's and the longer span's, each over its own (a model fitted before the longer span
        has only the window's). With ``groups`` (the joints of one arm at one time) only each group's largest
        stands: the two spans may point at two joints, and the signature models one faulty reading."""
        score = _larger_over_thresholds(detectors, (("sensor", self.signature_threshold),
                                                    ("sensor_long", self.signature_long_threshold)))
        if score is None:
            return None
        if groups is not None and len(score):
            _, inv = np.unique(groups, return_inverse=True)
            score = np.where(score < _group_max(inv, score), 0.0, score)
        return score

    def state(self, prefix: str) -> tuple[dict, dict[str, np.ndarray]]:
        return ({"feature_threshold": self.feature_threshold, "residual_thresholds": list(self.residual_thresholds),
                 "residual_channels": list(self.residual_channels), "signature_threshold": self.signature_threshold,
                 "actuator_threshold": self.actuator_threshold,
                 "signature_long_threshold": self.signature_long_threshold,
                 "actuator_long_threshold": self.actuator_long_threshold,
                 "actuator_misfit_threshold": self.actuator_misfit_threshold, "noise_threshold": self.noise_threshold,
                 "false_alarms_per_hour": self.false_alarms_per_hour, "report": self.report},
                {f"{prefix}.mean": self.normal.mean, f"{prefix}.precision": self.normal.precision})

    @classmethod
    def from_state(cls, meta: dict, arrays: dict[str, np.ndarray], prefix: str) -> "HealthModel":
        return cls(Gaussian(arrays[f"{prefix}.mean"], arrays[f"{prefix}.precision"]), float(meta["feature_threshold"]),
                   float(meta["false_alarms_per_hour"]), meta.get("report", {}), tuple(meta["residual_channels"]),
                   tuple(meta["residual_thresholds"]), meta.get("signature_threshold"), meta.get("actuator_threshold"),
                   meta.get("signature_long_threshold"), meta.get("actuator_long_threshold"),
                   meta.get("actuator_misfit_threshold"), meta.get("noise_threshold"))


@dataclass
class KnownFaults:
    """Per-class Gaussians (shared covariance) and how far each class's own windows reach."""

    classes: Gaussian
    reach: np.ndarray  # [K] score within which a class's validation windows lie (inf: class unseen)

    @classmethod
    def fit(cls, f: np.ndarray, y: np.ndarray, f_val: np.ndarray, y_val: np.ndarray) -> "KnownFaults":
        idx = _sample(len(y))
        classes = Gaussian.fit(f[idx], y[idx])
        reach = np.full(N_CLASSES, np.inf, np.float32)
        for c in range(N_CLASSES):
            own = f_val[y_val == c] if np.any(y_val == c) else f[y == c]
            if len(own) and np.isfinite(classes.mean[c]).all():
                reach[c] = np.quantile(classes.score(own, classes.mean[c]), KNOWN_QUANTILE)
        return cls(classes, reach)

    def is_known(self, f: np.ndarray, cls_idx: np.ndarray) -> np.ndarray:
        """Whether each window lies within the reach of the class named for it."""
        d = f.astype(np.float32) - self.classes.mean[cls_idx]
        score = ((d @ self.classes.precision) * d).sum(-1) / d.shape[-1]
        return np.nan_to_num(score, nan=np.inf) <= self.reach[cls_idx]

    def state(self, prefix: str) -> tuple[dict, dict[str, np.ndarray]]:
        return ({}, {f"{prefix}.means": self.classes.mean, f"{prefix}.precision": self.classes.precision,
                     f"{prefix}.reach": self.reach})

    @classmethod
    def from_state(cls, arrays: dict[str, np.ndarray], prefix: str) -> "KnownFaults":
        return cls(Gaussian(arrays[f"{prefix}.means"], arrays[f"{prefix}.precision"]), arrays[f"{prefix}.reach"])


def _larger_over_thresholds(detectors: dict[str, np.ndarray] | None, spans) -> np.ndarray | None:
    """The larger of the detectors' scores over their thresholds, of ``spans`` ((name, threshold or None), ...)
    where both are at hand (a span the log does not hold yet, ``NOT_HELD`` < 0, no say), or None."""
    detectors = detectors or {}
    scores = [np.maximum(detectors[k], 0.0) / t for k, t in spans if t is not None and k in detectors]
    return np.maximum.reduce(scores) if scores else None


def _group_max(inv: np.ndarray, values: np.ndarray) -> np.ndarray:
    """[N]: the largest of ``values`` (>= 0) among each window's group (``inv``: the group index of each)."""
    top = np.zeros(inv.max() + 1)
    np.maximum.at(top, inv, values)
    return top[inv]


def _in_group(inv: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """[N]: whether ``mask`` holds for any window of each window's group (``inv``: the group index of each)."""
    hit = np.zeros(inv.max() + 1 if len(inv) else 0, bool)
    np.logical_or.at(hit, inv, mask)
    return hit[inv]


def isolate(score: np.ndarray, verdict: np.ndarray, groups: np.ndarray,
            network_class: np.ndarray | None = None, frozen: np.ndarray | None = None,
            located: np.ndarray | None = None) -> np.ndarray:
    """Single-fault isolation among the windows of one group (the joints of one arm at one time).

    A fault on one joint disturbs the others through the coupling (their motion, their torques), but
    less than its own. A flagged window is coupling, and normal, where its score is below
    ``ISOLATION`` of the group's largest, or where the network calls it normal while it names a
    fault on another flagged joint of the group (the network was trained on the healthy joints of
    faulty runs as normal). Two joints as abnormal, or none flagged and named, stay flagged.
    Over that, where the sensor signature ``located`` a joint's reading (it is the joint that explains the
    whole arm's residuals: over the threshold, on the development arms over 90 % of the time the faulty one;
    :func:`verdicts` passes it from ``POINTED_LEVEL`` on) and that joint's verdict is a fault of the reading
    the signature models (``SIGNATURE_CLASSES``), that verdict stands and the others' verdicts of those
    classes are its coupling: the network reads one joint, and the moved links read as sensor faults of their
    own (on two 3-joint development arms 5 and 10 % of the healthy joints' windows of such runs). Not where
    the group holds a fault of another kind (an actuator's, a stuck reading's, unknown): its disturbance of
    the arm's torques reads as a sensor fault too, the reason the signature is silent in the health score
    there (:meth:`HealthModel.score`).
    Above all that, a flagged joint whose reading is ``frozen`` (:meth:`Preprocessor.frozen_scores` over 1) is the
    group's fault, and the others' flags are its coupling: a stuck reading on a light last link opens
    its loop and shakes the links below it harder than its own residuals show (on a 6-joint
    development arm the score rule put 510 of an F8 run's windows on the healthy joints). So is one whose
    reading is noisy (:meth:`HealthModel.noise_score`, passed in ``frozen`` by :func:`verdicts`): no
    coupling makes another joint's reading noisy.
    """
    if not len(score):
        return verdict
    _, inv = np.unique(groups, return_inverse=True)
    coupled = score < ISOLATION * _group_max(inv, np.nan_to_num(score, nan=0.0))
    if network_class is not None:
        named = _in_group(inv, (network_class != NORMAL_CLASS) & (verdict != NORMAL_CLASS))
        coupled |= named & (network_class == NORMAL_CLASS)
    out = np.where((verdict != NORMAL_CLASS) & coupled, NORMAL_CLASS, verdict)
    if located is not None:
        def reading_fault(v):  # of the classes the signature models (unknown and no verdict are not)
            return SIGNATURE_CLASSES[np.minimum(v, N_CLASSES)]
        # a located reading fault, where no fault of another kind is flagged (the signature's joint may be its echo)
        sure = (_in_group(inv, located & reading_fault(verdict))
                & ~_in_group(inv, (verdict != NORMAL_CLASS) & ~reading_fault(verdict)))
        out = np.where(sure & located, verdict, np.where(sure & ~located & reading_fault(out), NORMAL_CLASS, out))
    if frozen is not None:
        stuck = _in_group(inv, frozen & (verdict != NORMAL_CLASS))
        out = np.where(stuck, np.where(frozen, verdict, NORMAL_CLASS), out)
    return out


def _reading_coupling(score, fault, sensor, network_reads, own_fault, groups, threshold):
    """(fault, score) where a reading fault's coupling had silenced its signature (:meth:`HealthModel.score`):
    in a group whose sensor signature locates a joint (over the threshold) and whose other flagged joints are
    flagged by their features or residuals alone (the network calls them normal or a fault of the reading
    the signature models, ``network_reads``, and ``own_fault`` shows nothing: the actuator detector, a frozen
    reading), the located joint is the fault, its score at least its signature's, and the others' flags are
    its coupling: a reading fault moves the links, and the joints carrying them read it in their own
    residuals, which the network, reading one joint, takes for a reading fault of their own. :func:`verdicts`
    names it among the reading faults."""
    _, inv = np.unique(groups, return_inverse=True)
    located = sensor > threshold
    weak = fault & network_reads & ~own_fault
    mine = _in_group(inv, located) & ~_in_group(inv, fault & ~weak & ~located)
    return np.where(mine, located, fault), np.where(mine & located, np.maximum(score, sensor), score)


def _by_delivery(ranked, rows, misfit):
    """The actuator fault whose delivery (``preprocess.DELIVERY``) fits each of ``rows`` best (``misfit``), and that
    misfit; between faults of one delivery (an actuator offset alone or with a reading's, F1 and F5) the network's
    ranking (``ranked``, the other classes at -1)."""
    classes = np.flatnonzero(ACTUATOR_CLASSES)
    deliveries, first = np.unique(DELIVERY[classes], axis=0, return_index=True)
    fits = np.stack([misfit(rows, np.full(len(rows), classes[k])) for k in first], 1)  # [R, deliveries]
    best = deliveries[fits.argmin(1)]
    same = (DELIVERY[None, :, :] == best[:, None, :]).all(-1)  # [R, N_CLASSES]: classes of the best delivery
    return np.where(same, ranked, -1.0).argmax(1), fits.min(1)


def verdicts(proba: np.ndarray, f: np.ndarray, health: HealthModel, known: KnownFaults | None,
             x_in: np.ndarray | None = None, groups: np.ndarray | None = None,
             detectors: dict[str, np.ndarray] | None = None, frozen_score: np.ndarray | None = None,
             no_torque: np.ndarray | None = None, beyond: np.ndarray | None = None,
             gain_share: np.ndarray | None = None, offset_evidence: np.ndarray | None = None, misfit=None):
    """Per window: (health score, verdict). Verdicts are class indices, ``N_CLASSES`` for unknown fault.

    Normal where the score is at or below the threshold, where a reading fault located by the
    sensor signature explains the group's other flags (:func:`_reading_coupling`: on the 14
    multi-joint development arms +0 to +1.8 points, none lower), or where :func:`isolate` (with
    ``groups``) puts the fault on another joint; else the fault class the network ranks first
    (normal left out), or unknown where the window is beyond that class's reach. Where the actuator
    detector flags the window, the actuator fault whose delivery fits its effort best (``misfit``,
    :func:`_by_delivery`), the network choosing between faults of one delivery (F1 and F5); where
    that fit is within the misfit's threshold the window is that known fault whatever its features
    read (the reach has no say: an uncalibrated arm's features read an actuator gain as normal).
    Between an actuator stuck (F3: it delivers a torque, not the one asked) and broken (F4: it delivers
    none), what the window's effort shows decides (``no_torque``, :meth:`Preprocessor.no_torque`): on arms whose torques
    are large the network's own choice between the two was close to a coin's (a 6-joint
    development arm: 1 of 262 F4 windows named F4). Between a reading's offset (F6) and gain (F7) on
    the joint the sensor signature points at, its own split decides (``gain_share``,
    :meth:`Preprocessor.gain_share`, above ``READING_GAIN_SHARE``: a gain), before the test of the
    name's reach; where the signature is no detector (one joint), only where the network is unsure
    (``NETWORK_UNSURE``). Between an actuator offset (F1) and both offsets (F5), the network reading one joint
    and the sensor score (``BOTH_OFFSETS_LEVEL``) name it, but an actuator offset where ``offset_evidence``
    (:meth:`Preprocessor.offset_evidence`) is sure the reading is not offset (``OFFSET_SURE``). A window named an
    actuator fault is unknown where ``misfit(rows, classes)`` (:meth:`Preprocessor.actuator_misfit` of those rows'
    windows to those classes, asked for the flagged ones alone) is over its threshold, and so is a window whose
    reading's noise is over its own (:meth:`HealthModel.noise_score`: none of the ten changes it); that joint's
    reading shows its fault itself, as a frozen one does, in the isolation. A frozen reading
    (``frozen_score`` over 1, :meth:`Preprocessor.frozen_scores`) is a fault of its own, named stuck or zero (F8,
    F9: ``FROZEN_CLASSES``) by the network's ranking of the two, never unknown: the 6-joint development arms left 73
    of their 1,045 frozen windows unflagged and named 48 others another class (47 a reading's offset or gain).
    ``beyond``: :meth:`HealthModel.score`'s.
    """
    score = health.score(f, x_in, detectors, groups, beyond, frozen_score)
    frozen = None if frozen_score is None else frozen_score > health.threshold
    fault = score > health.threshold
    ranked = proba.copy()
    ranked[:, NORMAL_CLASS] = -1.0
    named = ranked.argmax(1)
    actuator = health.actuator_score(detectors)
    delivered = np.zeros(len(score), bool)  # windows whose effort is what the actuator fault named delivers
    if actuator is not None:  # the effort unlike the command: an actuator fault, whatever the network reads
        ranked[:, ~ACTUATOR_CLASSES] = -1.0
        flagged = actuator > health.threshold
        named = np.where(flagged, ranked.argmax(1), named)
        if misfit is not None and flagged.any():
            rows = np.flatnonzero(flagged)
            named[rows], fits = _by_delivery(ranked[rows], rows, misfit)
            if health.actuator_misfit_threshold is not None:
                delivered[rows] = fits <= health.actuator_misfit_threshold
    if frozen is not None and frozen.any():  # the reading's stuck or zero, whatever else the arm shows
        still = proba.copy()
        still[:, ~FROZEN_CLASSES] = -1.0
        named = np.where(frozen, still.argmax(1), named)
    if no_torque is not None:
        dead = np.isin(named, (ACTUATOR_STUCK, ACTUATOR_BROKEN))
        named = np.where(dead, np.where(no_torque, ACTUATOR_BROKEN, ACTUATOR_STUCK), named)
    noise = health.noise_score(detectors)
    noisy = np.zeros(len(score), bool) if noise is None else noise > health.threshold
    shows = noisy if frozen is None else frozen | noisy  # the joint's reading shows its fault itself
    sensor = health.sensor_score(detectors, groups)
    if groups is not None and sensor is not None:
        own_fault = shows if actuator is None else shows | (actuator > health.threshold)
        was = fault
        network_reads = SIGNATURE_CLASSES[proba.argmax(1)] | (proba.argmax(1) == NORMAL_CLASS)
        fault, score = _reading_coupling(score, fault, sensor, network_reads, own_fault, groups, health.threshold)
        reading = proba.copy()  # a joint the signature made the fault: among the reading faults it models
        reading[:, ~SIGNATURE_CLASSES[:N_CLASSES]] = -1.0
        named = np.where(fault & ~was, reading.argmax(1), named)
    one_joint = "sensor" not in (detectors or {})  # no signature detector's channel: one joint
    if gain_share is not None and (sensor is not None or one_joint):  # (not a model whose detector was dropped)
        pointed = np.isin(named, (SENSOR_OFFSET, SENSOR_GAIN)) & (gain_share >= 0)  # where it points (>= 0 there)
        if sensor is None:  # one joint: only where the network is unsure between the two
            gain_odds = proba[:, SENSOR_GAIN] / (proba[:, SENSOR_OFFSET] + proba[:, SENSOR_GAIN] + 1e-12)
            pointed &= np.abs(gain_odds - 0.5) < NETWORK_UNSURE - 0.5
        named = np.where(pointed, np.where(gain_share > READING_GAIN_SHARE, SENSOR_GAIN, SENSOR_OFFSET), named)
    out = np.where(fault, named, NORMAL_CLASS)
    if misfit is not None and health.actuator_misfit_threshold is not None:  # an actuator fault unlike the ten's
        rows = np.flatnonzero(fault & ACTUATOR_CLASSES[named])
        if len(rows):
            out[rows[misfit(rows, named[rows]) > health.actuator_misfit_threshold]] = N_CLASSES
    out[noisy] = N_CLASSES  # a reading noisier than any of the ten reads (noisy windows are faults: in the score)
    if known is not None and fault.any():
        # beyond the calibrated reference the features are the motion's: no say in the reach either; nor where the
        # effort shows the named fault's delivery (an uncalibrated arm's features read an actuator gain as normal)
        out[fault & ~known.is_known(f, named) & (True if beyond is None else ~beyond) & ~delivered] = N_CLASSES
    if frozen is not None:  # a frozen reading is a fault the ten know, however its window reads
        out = np.where(frozen, named, out)
    if sensor is not None:  # an actuator offset with a sensor fault on the same joint: the network reads one joint
        out[(out == ACTUATOR_OFFSET) & (sensor > BOTH_OFFSETS_LEVEL)] = BOTH_OFFSETS  # and cannot see the arm's part
        if offset_evidence is not None:  # where the arm's torques are sure the reading is not offset: the actuator's
            out[(out == BOTH_OFFSETS) & (offset_evidence < -OFFSET_SURE)] = ACTUATOR_OFFSET
    if groups is not None:
        located = None if sensor is None else sensor > POINTED_LEVEL * health.threshold  # (its group's largest alone)
        out = isolate(score, out, groups, proba.argmax(1), shows, located)
    return score, out
