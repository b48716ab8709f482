"""What a model knows about *normal* behaviour, and what it does to raw windows before the network.

In a closed loop a sensor fault hides from the tracking error (the controller tracks the faulty
reading); it shows in the consistency of torque and motion. ``TorqueModel`` is a linear
inverse-dynamics model of the robot, fitted by least squares on its *normal* runs only: each
joint's torque command from the reference motion of the whole arm (``regressors``), and two
channels are appended to the network's input: ``command_residual = command - model`` and
``effort_residual = effort - model``. On a normal joint both are near zero; an offset or a gain
on the sensor or the actuator leaves a clear trace, and the effort residual is free of an
actuator offset's constant, so a sensor fault on top of one (F5 against F1) still shows.

``Normalizer`` standardises every channel against normal behaviour. What depends on the robot
(the torque-scale channels and the tracking errors, ``ROBOT_SCALED``) is fitted per robot: per
simulated arm at training, by ``jointdiag calibrate`` on a real one. What carries the class
(positions and velocities: a sensor stuck at 0.3 rad against one reading 0) keeps the training
statistics, so calibration never moves a class.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from replay import NORMAL_CLASS, LogError, Resampled

RESIDUAL_CHANNELS = ("command_residual", "effort_residual")
ROBOT_SCALED = ("tracking_error", "velocity_error", "effort", "command", "actuator_residual", *RESIDUAL_CHANNELS)
_NEEDS = ("reference", "reference_velocity", "command", "effort")
COMPRESS = 1.0  # k of the asinh compression: linear within one normal spread, logarithmic beyond
COULOMB_SMOOTHING = 0.01  # rad/s, as the friction model: tanh(v / eps) instead of sign(v)
MAX_FIT_ROWS = 60_000  # samples a least-squares fit uses: plenty for <= ~100 weights a joint
RIDGE = 1e-8  # relative ridge on the standardised regressors, for conditioning only


def regressors(r: np.ndarray, rd: np.ndarray, rdd: np.ndarray, joint: int) -> np.ndarray:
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
    """
    th, thd, thdd = np.cumsum(r, -1), np.cumsum(rd, -1), np.cumsum(rdd, -1)
    J = r.shape[-1]
    carried = range(joint, J)
    cols = [np.cos(th[:, a]) for a in carried] + [np.sin(th[:, a]) for a in carried]
    for a in carried:
        for b in range(J):
            d = th[:, a] - th[:, b]
            cols.append(np.cos(d) * thdd[:, b])
            if a != b:
                cols.append(np.sin(d) * thd[:, b] ** 2)
    if joint > 0:  # the joint's own rotor (armature) inertia; for joint 1 it is th''_1 above
        cols.append(rdd[:, joint])
    cols += [rd[:, joint], np.tanh(rd[:, joint] / COULOMB_SMOOTHING), np.ones(len(r))]
    return np.stack(cols, axis=-1)


def _motion(signals: dict[str, np.ndarray], rate_hz: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r, rd = signals["reference"], signals["reference_velocity"]
    return r, rd, np.gradient(rd, 1.0 / rate_hz, axis=0)


@dataclass
class TorqueModel:
    """Least-squares inverse dynamics of one robot: ``weights[i]`` for joint i's regressors."""

    weights: list[np.ndarray]
    rate_hz: float

    @property
    def joints(self) -> int:
        return len(self.weights)

    @classmethod
    def fit(cls, logs: list[Resampled]) -> "TorqueModel":
        """Fit on normal logs of one robot (all at one rate, with reference and command)."""
        rate, J = logs[0].rate_hz, len(logs[0].names)
        parts = []
        for res in logs:
            r, rd, rdd = _motion(res.signals, rate)
            ok = res.valid.all(1) & np.isfinite(res.signals["command"]).all(1) & np.isfinite(r).all(1)
            ok[[0, -1]] = False  # one-sided differences at the edges
            parts.append((r[ok], rd[ok], rdd[ok], res.signals["command"][ok]))
        r, rd, rdd, cmd = (np.concatenate([p[k] for p in parts]) for k in range(4))
        keep = slice(None, None, max(1, len(r) // MAX_FIT_ROWS))
        r, rd, rdd, cmd = r[keep], rd[keep], rdd[keep], cmd[keep]
        weights = []
        for i in range(J):
            phi = regressors(r, rd, rdd, i)
            scale = np.sqrt((phi ** 2).mean(0)) + 1e-12
            a = phi / scale
            gram = a.T @ a
            w = np.linalg.solve(gram + RIDGE * np.trace(gram) / len(gram) * np.eye(len(gram)), a.T @ cmd[:, i])
            weights.append(w / scale)
        return cls(weights, float(rate))

    def predict(self, signals: dict[str, np.ndarray]) -> np.ndarray:
        """The model's torque [M, J] for the reference motion in ``signals``."""
        r, rd, rdd = _motion(signals, self.rate_hz)
        return np.stack([regressors(r, rd, rdd, i) @ w for i, w in enumerate(self.weights)], axis=-1)

    def residuals(self, res: Resampled) -> np.ndarray:
        """[M, J, 2]: the command and the delivered effort, each minus the model's torque."""
        model = self.predict(res.signals)
        return np.stack([res.signals["command"] - model, res.signals["effort"] - model], axis=-1)

    def to_dict(self) -> dict:
        return {"weights": [w.tolist() for w in self.weights], "rate_hz": self.rate_hz}

    @classmethod
    def from_dict(cls, d: dict) -> "TorqueModel":
        return cls([np.asarray(w, np.float64) for w in d["weights"]], float(d["rate_hz"]))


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
    """A robot's normal part: its torque model (log level) and the normalisation (window level)."""

    channels: tuple[str, ...]  # the raw channels windows are cut from
    torque: TorqueModel | None  # None: the input has no torque channels (the fused input)
    normalizer: Normalizer

    @staticmethod
    def uses_torque(channels) -> bool:
        return all(c in channels for c in _NEEDS)

    @property
    def input_channels(self) -> tuple[str, ...]:
        return self.channels + (RESIDUAL_CHANNELS if self.uses_torque(self.channels) else ())

    def extra(self, res: Resampled) -> np.ndarray | None:
        """The channels computed on the log's grid and appended to the raw ones (the torque residuals)."""
        if not self.uses_torque(self.channels):
            return None
        missing = [k for k in _NEEDS if k not in res.signals]
        if missing:
            raise LogError(f"the model's input channels need the reference and command topic, which this log lacks "
                           f"({', '.join(missing)}); name the topic with --command-topic")
        if self.torque is None or self.torque.joints != len(res.names):
            have = "no torque model" if self.torque is None else f"a torque model of a {self.torque.joints}-joint arm"
            raise ValueError(f"the model has {have}; this log's arm has {len(res.names)} joint(s): calibrate the "
                             "model on this robot's normal logs first (jointdiag calibrate)")
        return self.torque.residuals(res)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Windows [N, C', L] with the extra channels -> network input."""
        return self.normalizer(x)

    def to_dict(self) -> dict:
        return {"channels": list(self.channels), "torque": self.torque and self.torque.to_dict(),
                "normalizer": self.normalizer.to_dict()}

    @classmethod
    def from_dict(cls, d: dict) -> "Preprocessor":
        return cls(tuple(d["channels"]), d["torque"] and TorqueModel.from_dict(d["torque"]),
                   Normalizer.from_dict(d["normalizer"]))
