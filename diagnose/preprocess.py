"""What a model does to raw windows before the network: a torque-model residual, then standardisation.

In a closed loop a sensor fault hides from the tracking error (the controller tracks the
faulty reading); it shows in the consistency of torque and motion. ``TorqueModel`` is a
linear inverse-dynamics model of one joint, fitted by least squares on the *normal*
training windows only:

    command ~ w . [cos r, sin r, r'', r', tanh(r' / 0.01), 1]

(gravity, inertia, viscous and Coulomb friction of the reference motion r), and two channels
are appended to the network's input: ``command_residual = command - model`` and
``effort_residual = effort - model``. On a normal joint both are near zero; an offset or a
gain on the sensor or the actuator leaves a clear trace, and the effort residual is free of
an actuator offset's constant, so a sensor fault on top of one (F5 against F1) still shows.
For a multi-link arm the coupling of the other links is not in the features and adds to
the residual's spread.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from replay import NORMAL_CLASS
_NEEDS = ("reference", "reference_velocity", "command")
COMPRESS = 1.0  # k of the asinh compression: linear within one normal spread, logarithmic beyond


def _features(r: np.ndarray, rd: np.ndarray, rate_hz: float) -> np.ndarray:
    rdd = np.gradient(rd, 1.0 / rate_hz, axis=-1)
    return np.stack([np.cos(r), np.sin(r), rdd, rd, np.tanh(rd / 0.01), np.ones_like(r)], axis=-1)


@dataclass
class TorqueModel:
    weights: np.ndarray  # [6]
    rate_hz: float

    @classmethod
    def fit(cls, x: np.ndarray, y: np.ndarray, channels, rate_hz: float) -> "TorqueModel":
        """Least squares on the normal windows of ``x`` [N, C, L] (all windows if none is normal)."""
        i = [list(channels).index(c) for c in _NEEDS]
        pick = x[y == NORMAL_CLASS] if (y == NORMAL_CLASS).any() else x
        pick = pick[:: max(1, len(pick) // 2000)].astype(np.float64)  # 2,000 windows are plenty for 6 weights
        f = _features(pick[:, i[0]], pick[:, i[1]], rate_hz)[:, 2:-2]  # edges: one-sided differences
        w, *_ = np.linalg.lstsq(f.reshape(-1, f.shape[-1]), pick[:, i[2], 2:-2].reshape(-1), rcond=None)
        return cls(w, rate_hz)

    def residuals(self, x: np.ndarray, channels) -> np.ndarray:
        """[N, 2, L]: the command and the delivered effort, each minus the model's torque."""
        i = [list(channels).index(c) for c in (*_NEEDS, "effort")]
        x64 = x.astype(np.float64)
        model = _features(x64[:, i[0]], x64[:, i[1]], self.rate_hz) @ self.weights
        return np.stack([x64[:, i[2]] - model, x64[:, i[3]] - model], axis=1).astype(np.float32)

    def to_dict(self) -> dict:
        return {"weights": self.weights.tolist(), "rate_hz": self.rate_hz}

    @classmethod
    def from_dict(cls, d: dict) -> "TorqueModel":
        return cls(np.asarray(d["weights"], np.float64), float(d["rate_hz"]))


@dataclass
class Normalizer:
    """Per-channel standardisation against *normal* behaviour, fitted on training windows only.

    Mean and spread come from the training windows labelled normal (all of them when there
    are none), and the standardised values z pass through ``k asinh(z / k)``: deviations up
    to about k normal spreads stay linear, while a stuck actuator's 60 N m is compressed to a
    logarithm instead of setting the scale and flattening a sensor offset's 0.4 N m.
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
    """Raw windows [N, C, L] -> network input [N, C', L]: append the torque residual, standardise."""

    channels: tuple[str, ...]
    torque: TorqueModel | None
    normalizer: Normalizer

    @classmethod
    def fit(cls, x: np.ndarray, y: np.ndarray, channels, rate_hz: float) -> "Preprocessor":
        torque = TorqueModel.fit(x, y, channels, rate_hz) if all(c in channels for c in _NEEDS + ("effort",)) else None
        pre = cls(tuple(channels), torque, Normalizer(np.zeros(1, np.float32), np.ones(1, np.float32)))
        pre.normalizer = Normalizer.fit(pre._extend(x), y)
        return pre

    @property
    def input_channels(self) -> tuple[str, ...]:
        return self.channels + (("command_residual", "effort_residual") if self.torque else ())

    def _extend(self, x: np.ndarray) -> np.ndarray:
        if self.torque is None:
            return x
        return np.concatenate([x, self.torque.residuals(x, self.channels)], axis=1)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return self.normalizer(self._extend(x))

    def to_dict(self) -> dict:
        return {"channels": list(self.channels), "torque": self.torque and self.torque.to_dict(),
                "normalizer": self.normalizer.to_dict()}

    @classmethod
    def from_dict(cls, d: dict) -> "Preprocessor":
        return cls(tuple(d["channels"]), d["torque"] and TorqueModel.from_dict(d["torque"]),
                   Normalizer.from_dict(d["normalizer"]))
