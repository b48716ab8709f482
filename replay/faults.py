"""The fault catalogue: the ten health states of Pan, Qu & Peng (2022), Table 2.

A fault acts inside the control loop (paper Eq. 5):

    D(q) q'' + C(q, q') q' + G(q) = rho * dz(tau) + f_a  (actuator: gain rho, offset f_a)
    y = lambda * x + f_b (+ bursts)                      (sensor:   gain lambda, offset f_b)

Two more parameters make faults outside the paper's ten (``custom_fault``): ``dead_zone``, an
actuator that delivers nothing below that torque magnitude and that much less above it
(dz(tau) = sign(tau) max(|tau| - dead_zone, 0)), and ``burst_std``, a position sensor that reads
with bursts of white noise of that standard deviation (``BURST_S`` long, ``BURST_GAP_S`` apart
on average) inside the control loop.

``f_b`` is added to the position reading only: the velocity is what an encoder-derived
velocity would read, ``lambda * q'`` (a constant offset has no derivative, a stuck or dead
encoder reads zero velocity).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from .errors import ConfigError


BURST_S = 0.2  # a noise burst of the position sensor (burst_std) lasts this long ...
BURST_GAP_S = 1.0  # ... and the bursts start this far apart on average (a Poisson process)


@dataclass(frozen=True)
class Fault:
    """One health state: stable id, short name, description and its parameters."""

    id: str
    name: str
    description: str
    rho: float = 1.0
    f_a: float = 0.0
    lam: float = 1.0
    f_b: float = 0.0
    dead_zone: float = 0.0  # N m
    burst_std: float = 0.0  # rad

    @property
    def slug(self) -> str:
        """File-name form, e.g. ``actuator-stuck``."""
        return self.name.replace(" & ", "-").replace(" ", "-")

    @property
    def label(self) -> str:
        """Display form, e.g. ``F3 actuator stuck``."""
        return f"{self.id} {self.name}"

    @property
    def is_normal(self) -> bool:
        return (self.rho == 1.0 and self.f_a == 0.0 and self.lam == 1.0 and self.f_b == 0.0
                and self.dead_zone == 0.0 and self.burst_std == 0.0)

    def as_dict(self) -> dict:
        return asdict(self)


FAULTS: tuple[Fault, ...] = (
    Fault("F1", "actuator offset", "the actuator adds a constant torque (ErrA1)", f_a=5.0),
    Fault("F2", "actuator gain", "the actuator delivers 80 % of the command (ErrA2)", rho=0.8),
    Fault("F3", "actuator stuck", "the actuator delivers a constant torque, whatever the command (ErrA3)",
          rho=0.0, f_a=30.0),
    Fault("F4", "actuator broken", "the actuator delivers no torque (ErrA4)", rho=0.0),
    Fault("F5", "actuator & sensor offset", "constant torque offset and constant position offset together",
          f_a=5.0, f_b=0.1),
    Fault("F6", "sensor offset", "the position sensor reads a constant 0.1 rad too high (ErrS1)", f_b=0.1),
    Fault("F7", "sensor gain", "the sensor reads 80 % of the true value (ErrS2)", lam=0.8),
    Fault("F8", "sensor stuck", "the sensor reads a constant 0.3 rad, whatever the motion (ErrS3)",
          lam=0.0, f_b=0.3),
    Fault("F9", "sensor zero", "the sensor reads zero (ErrS4)", lam=0.0),
    Fault("F10", "normal", "no fault"),
)

# The class constants, defined here once: class index i is FAULTS[i].
FAULT_IDS: tuple[str, ...] = tuple(f.id for f in FAULTS)
CLASS_LABELS: tuple[str, ...] = tuple(f.label for f in FAULTS)  # "F3 actuator stuck"
N_CLASSES: int = len(FAULTS)
NORMAL: Fault = FAULTS[-1]
NORMAL_CLASS: int = FAULTS.index(NORMAL)  # the class index of "normal" (9)
# A verdict is a class index, or UNKNOWN_CLASS: a fault unlike every one of the ten.
UNKNOWN_CLASS: int = N_CLASSES
VERDICT_IDS: tuple[str, ...] = (*FAULT_IDS, "unknown")
VERDICT_LABELS: tuple[str, ...] = (*CLASS_LABELS, "unknown fault")
# A window that touches a gap in the log gets no verdict: some of its samples are not there (the health
# check's thresholds were set on whole windows, and the network would read the interpolation).
NO_VERDICT: int = N_CLASSES + 1
NO_VERDICT_LABEL = "no verdict"
# Ground truth per sample is a class index, NO_TRUTH where the log has none, or OTHER_FAULT where it names a state
# that is none of the ten (``custom_fault``'s "custom"): a fault to be flagged that no class names.
NO_TRUTH: int = -1
OTHER_FAULT: int = -2
OTHER_FAULT_ID = "other"
OTHER_FAULT_LABEL = "a fault outside the ten"


def truth_id(truth: int) -> str | None:
    """``F1`` ... ``F10``, ``other`` (a fault outside the ten); None where there is no ground truth."""
    return FAULT_IDS[truth] if truth >= 0 else OTHER_FAULT_ID if truth == OTHER_FAULT else None


def truth_label(truth: int) -> str | None:
    """``F3 actuator stuck``, ``a fault outside the ten``; None where there is no ground truth."""
    return CLASS_LABELS[truth] if truth >= 0 else OTHER_FAULT_LABEL if truth == OTHER_FAULT else None


def verdict_id(verdict: int) -> str | None:
    """``F1`` ... ``F10``, ``unknown``; None for ``NO_VERDICT`` (null in the tables)."""
    return None if verdict == NO_VERDICT else VERDICT_IDS[verdict]

_BY_ID = {f.id: f for f in FAULTS}


def fault_catalog() -> tuple[Fault, ...]:
    """All ten classes in class-id order (class index i is ``FAULTS[i]``)."""
    return FAULTS


def get_fault(fault_id: str) -> Fault:
    """Look a fault up by id (case-insensitive, ``f3`` or ``F3``)."""
    fault = _BY_ID.get(fault_id.strip().upper())
    if fault is None:
        raise ConfigError(f"unknown fault id {fault_id!r}; known: {', '.join(FAULT_IDS)}")
    return fault


def class_index(fault_id: str) -> int:
    """Class index 0..9 of a fault id (``F1`` -> 0, ``F10`` -> 9)."""
    return FAULT_IDS.index(get_fault(fault_id).id)


def class_of(fault_id: str | None) -> int:
    """Class index of a ground-truth fault id, or -1 when it is not one of the ten (unknown)."""
    fault = _BY_ID.get((fault_id or "").strip().upper())
    return FAULT_IDS.index(fault.id) if fault is not None else -1


def parse_faults(spec: str) -> list[Fault]:
    """``all`` or a comma-separated list of ids, in the order given, without repeats."""
    if spec.strip().lower() == "all":
        return list(FAULTS)
    out: list[Fault] = []
    for part in spec.split(","):
        if part.strip():
            fault = get_fault(part)
            if fault not in out:
                out.append(fault)
    if not out:
        raise ConfigError(f"no fault ids in {spec!r}")
    return out


def custom_fault(rho: float = 1.0, f_a: float = 0.0, lam: float = 1.0, f_b: float = 0.0,
                 dead_zone: float = 0.0, burst_std: float = 0.0) -> Fault:
    """A fault with user-given parameters (id ``custom``)."""
    params = (("rho", rho), ("f_a", f_a), ("lambda", lam), ("f_b", f_b), ("dead_zone", dead_zone),
              ("burst_std", burst_std))
    for name, value in params:
        if not math.isfinite(value):
            raise ConfigError(f"custom fault parameter {name} must be a finite number, got {value}")
    for name, value in params[4:]:
        if value < 0:
            raise ConfigError(f"custom fault parameter {name} must be >= 0, got {value}")
    shown = params[:4] + tuple((n, v) for n, v in params[4:] if v)  # the extra two only when set
    return Fault("custom", "custom", ", ".join(f"{n}={v:g}" for n, v in shown), rho=rho, f_a=f_a, lam=lam, f_b=f_b,
                 dead_zone=dead_zone, burst_std=burst_std)
