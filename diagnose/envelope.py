"""The motion a robot was calibrated on: each joint's range and top speed over the calibration logs.

A log that moves beyond it is diagnosed by a health check that never saw such motion: ``replay`` and
``batch`` say for how long (:func:`beyond_envelope`). Where the envelope is of the reference (what
the robot was told to do, which no sensor fault moves), a window whose reference leaves it
(:func:`windows_beyond`) is not flagged by the network's features alone: they compare the window
with the calibration's normal windows, and far from those motions a far feature vector is the
motion's, not a fault's. The physics detectors, fitted models of the robot, still speak there.
"""

from __future__ import annotations

import numpy as np

from replay import Resampled

from .preprocess import MOTION_SIGNALS

# A joint is beyond its calibration's motion where its position leaves the calibrated range by more than this
# share of the range's width, or its speed passes the calibrated top speed by this share ...
ENVELOPE_MARGIN = 0.05
ENVELOPE_FLOOR = 0.01  # ... and by at least this (rad, rad/s): a joint at rest in calibration has no width


def motion_envelope(logs: list[Resampled], channels) -> dict:
    """Each joint's range of motion and top speed over the calibration logs' usable samples: of the
    reference where a model reads one (a sensor fault moves the reading, not the reference), else of
    the measured position."""
    pos, vel = MOTION_SIGNALS["reference" if "reference" in channels else "position"]
    q = np.concatenate([np.where(r.valid, r.signals[pos], np.nan) for r in logs])
    v = np.concatenate([np.where(r.valid, np.abs(r.signals[vel]), np.nan) for r in logs])
    return {"position": pos, "velocity": vel, "low": np.nanmin(q, 0).tolist(), "high": np.nanmax(q, 0).tolist(),
            "speed": np.nanmax(v, 0).tolist()}


def _outside(envelope: dict, q: np.ndarray, v: np.ndarray, joints=slice(None)) -> np.ndarray:
    """Where positions ``q`` and velocities ``v`` [..., K] leave ``envelope`` (:data:`ENVELOPE_MARGIN`,
    :data:`ENVELOPE_FLOOR`); along their last axis the envelope's joints ``joints``."""
    low, high, speed = (np.asarray(envelope[k], np.float64)[joints] for k in ("low", "high", "speed"))
    margin = np.maximum(ENVELOPE_MARGIN * (high - low), ENVELOPE_FLOOR)
    return (q < low - margin) | (q > high + margin) | (np.abs(v) > speed + np.maximum(ENVELOPE_MARGIN * speed,
                                                                                      ENVELOPE_FLOOR))


def beyond_envelope(envelope: dict | None, res: Resampled, within: np.ndarray | None = None) -> np.ndarray | None:
    """[J]: seconds of ``res`` (of its samples ``within`` [M], default all) each joint spends beyond
    ``envelope``; None without one."""
    if not envelope:
        return None
    beyond = res.valid & _outside(envelope, res.signals[envelope["position"]], res.signals[envelope["velocity"]])
    if within is not None:
        beyond &= within[:, None]
    return beyond.sum(0) / res.rate_hz


def windows_beyond(envelope: dict | None, channels, x_raw: np.ndarray, joints: np.ndarray | None) -> np.ndarray | None:
    """[N]: whether each raw window [N, C, L] (of the model's ``channels``) of joint ``joints`` [N] has a sample
    whose reference leaves ``envelope``; None without an envelope of the reference, or without ``joints``."""
    if not envelope or envelope["position"] != "reference" or joints is None:
        return None
    q, v = (x_raw[:, list(channels).index(envelope[k])] for k in ("position", "velocity"))
    return _outside(envelope, q.T, v.T, np.asarray(joints)).any(0)  # [L, N]: the joints along the last axis
