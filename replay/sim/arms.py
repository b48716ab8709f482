"""Randomly drawn arms: many planar arms, each with its own links, friction, payload, controller and reference.

A diagnoser trained on one arm learns that arm's "normal". To train one that carries across
arms, simulate many: :func:`draw_arms` draws K arms from :class:`ArmRanges`, seeded, and each
drawn arm turns into the :class:`SimulationConfig` that simulates it::

    arms = draw_arms(8, joints=3, seed=0)
    config = arms[2].config(duration_s=40.0, rate_hz=100.0, snr_db=10.0)
    runs = simulate_runs(config, specs)          # every run's metadata carries arms[2].arm_id

``draw_arms(..., outside=True, beyond=1.5)`` draws arms with every parameter outside the ranges,
up to 1.5 times beyond them (targets for a transfer test).

Every drawn arm can hold itself up and track its reference (a test checks 1, 3 and 6 joints):

- its joints are geared: each has an armature (the motor's rotor inertia seen through the
  gearbox), drawn as a ratio of the link-side inertia the joint moves. Without it the PD loop,
  tuned per joint on the diagonal of the home-pose inertia, meets the full, ill-conditioned
  inertia matrix of a long chain (its smallest eigenvalues are tiny) and the 1 kHz step goes
  unstable; a ratio r bounds the largest eigenvalue of D(q)^-1 diag(D(0)) by (1 + r) / r;
- each joint's torque limit is sized for the arm's own load (:func:`torque_limits_for`);
- the per-link ranges keep every link large enough that its friction stays small against
  its controller's stiffness.

The default arm (``SimulationConfig()``, direct drive, 60 N m) is left as it always was.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, fields, replace

import numpy as np

from ..errors import ConfigError
from .dynamics import ArmParams, PlanarArm
from .simulate import REFERENCE_SPAN, SimulationConfig

TORQUE_MARGIN = 1.5  # a joint's limit is this many times the worst torque its reference asks for ...
TORQUE_FLOOR_NM = 60.0  # ... and at least this (the default arm's limit)
_ARM_STREAM = 0x41524D  # "ARM": arm draws use their own random stream, apart from the runs' seeds


@dataclass(frozen=True)
class ArmRanges:
    """Where each parameter of a drawn arm is drawn from, uniformly: (low, high), SI units.

    Per link: ``mass_kg``, ``length_m``, ``com_fraction`` (the centre of mass as a fraction of
    the link's length from its joint; inertia is a slender link's, m l^2 / 12 about it),
    ``viscous`` (N m s/rad) and ``coulomb`` (N m) friction of its joint, ``armature_ratio``
    (its armature over the link-side inertia the joint moves with the arm stretched out; a
    servo's rotor is commonly sized at 1/5 to 1/1 of its load). Per arm: ``payload_kg`` (a point
    mass at the tip of the last link), ``bandwidth_rad_s`` (the PD loop's), and the reference's
    frequency band, its low edge from ``band_low_hz`` and its high edge from ``band_high_hz``.
    The default arm (2 kg, 0.4 m, centre of mass mid-link, 0.05 N m s/rad, 0.1 N m, no payload,
    30 rad/s, 0.05-0.5 Hz) lies inside every range but the armature's: it is direct-drive.
    """

    mass_kg: tuple[float, float] = (1.0, 4.0)
    length_m: tuple[float, float] = (0.25, 0.6)
    com_fraction: tuple[float, float] = (0.35, 0.65)
    viscous: tuple[float, float] = (0.02, 0.2)
    coulomb: tuple[float, float] = (0.05, 0.3)
    armature_ratio: tuple[float, float] = (0.2, 1.0)
    payload_kg: tuple[float, float] = (0.0, 2.0)
    bandwidth_rad_s: tuple[float, float] = (25.0, 50.0)
    band_low_hz: tuple[float, float] = (0.03, 0.08)
    band_high_hz: tuple[float, float] = (0.3, 0.7)

    def __post_init__(self) -> None:
        for f in fields(self):
            if len(getattr(self, f.name)) != 2:
                raise ConfigError(f"arm range {f.name} = {getattr(self, f.name)}: expected (low, high)")
        for name, (lo, hi) in self.items():
            what = _describe(name, lo, hi)
            if not (math.isfinite(lo) and math.isfinite(hi)):
                raise ConfigError(f"{what}: must be finite")
            if lo > hi:
                raise ConfigError(f"{what}: low is above high")
            if lo < 0 or (lo == 0 and name not in _MAY_BE_ZERO):
                raise ConfigError(f"{what}: must be {'>= 0' if name in _MAY_BE_ZERO else '> 0'}")
            if name in _ROBOT_SCALE and not _ROBOT_SCALE[name][0] <= lo <= hi <= _ROBOT_SCALE[name][1]:
                raise ConfigError(f"{what}: outside a robot's ({_ROBOT_SCALE[name][0]:g} to "
                                  f"{_ROBOT_SCALE[name][1]:g}); the simulated arm would not hold itself up or track")
        if self.com_fraction[1] > 1:
            raise ConfigError(f"{_describe('com_fraction', *self.com_fraction)}: the centre of mass must lie on "
                              f"the link (a fraction in 0..1)")
        _check_band(self.band_low_hz, self.band_high_hz, 1.0)
        fastest = 2 * math.pi * self.band_high_hz[1]
        if self.bandwidth_rad_s[0] < fastest:
            raise ConfigError(f"{_describe('bandwidth_rad_s', *self.bandwidth_rad_s)}: a loop slower than the "
                              f"reference's fastest band edge ({self.band_high_hz[1]:g} Hz, {fastest:.3g} rad/s) "
                              "cannot track it")

    def items(self) -> list[tuple[str, tuple[float, float]]]:
        return [(f.name, tuple(float(x) for x in getattr(self, f.name))) for f in fields(self)]


def _describe(name: str, lo: float, hi: float) -> str:
    return f"arm range {name} = ({lo:g}, {hi:g})"


def _check_band(low: tuple[float, float], high: tuple[float, float], beyond: float) -> None:
    """The highest low edge must stay below the lowest high edge (drawn up to ``beyond`` outside)."""
    if low[1] * beyond >= high[0] / beyond:
        drawn = f" drawn {beyond:g}x outside," if beyond > 1 else ""
        raise ConfigError(f"{_describe('band_low_hz', *low)} and band_high_hz = ({high[0]:g}, {high[1]:g}):"
                          f"{drawn} a band could have low >= high")


_MAY_BE_ZERO = {"payload_kg", "com_fraction"}  # a payload of nothing, a centre of mass at the joint
# What a robot's links are (a link of 1 cm to 10 m, 10 g to a tonne): a link of a nanometre (inertia ~1e-18)
# drew logs that tracked nothing, 1e6 kg ones torques of 1e7 N m, and both were written without a word.
_ROBOT_SCALE = {"mass_kg": (0.01, 1000.0), "length_m": (0.01, 10.0), "payload_kg": (0.0, 1000.0)}
_PER_LINK = ("mass_kg", "length_m", "com_fraction", "viscous", "coulomb", "armature_ratio")
_UPPER = {"com_fraction": 1.0}  # physical upper bounds (else none)


@dataclass(frozen=True)
class DrawnArm:
    """One drawn arm: its id, its physics and its controller and reference settings."""

    arm_id: str
    params: ArmParams  # links, friction, armature and payload
    bandwidth_rad_s: float
    reference_band_hz: tuple[float, float]
    torque_limit: tuple[float, ...]  # N m per joint, from the arm's own load

    @property
    def joints(self) -> int:
        return len(self.params.mass)

    @property
    def payload_kg(self) -> float:
        return self.params.payload

    def settings(self) -> dict:
        """The SimulationConfig fields this arm sets."""
        return {"joints": self.joints, "arm": self.params, "torque_limit": self.torque_limit,
                "bandwidth_rad_s": self.bandwidth_rad_s, "reference_band_hz": self.reference_band_hz,
                "arm_id": self.arm_id}

    def config(self, base: SimulationConfig | None = None, **settings) -> SimulationConfig:
        """The config that simulates this arm: ``base`` (default: the defaults) with ``settings``
        (duration_s, rate_hz, snr_db, ...); the arm's own fields (``settings()``) come from the arm.
        The torque limits were sized for the default joint limit (pi/2 rad)."""
        clash = sorted(set(settings) & set(self.settings()))
        if clash:
            raise ConfigError(f"{', '.join(clash)} come(s) from the drawn arm {self.arm_id}, not from the settings")
        return replace(base or SimulationConfig(), **settings, **self.settings())


def torque_limits_for(params: ArmParams, reference_band_hz: tuple[float, float],
                  joint_limit_rad: float = SimulationConfig.joint_limit_rad) -> tuple[float, ...]:
    """Each joint's torque limit, sized for the arm's own load (as a robot's drives are for its task).

    TORQUE_MARGIN x (the joint's worst static gravity torque + the torque to give the whole
    arm the reference's peak acceleration), at least TORQUE_FLOOR_NM. Both terms are worst
    cases: gravity pulls hardest with the arm stretched out level (q = 0), where every entry of
    D is largest too, and a multi-sine within REFERENCE_SPAN x the joint limit accelerates at
    most by that span x (2 pi f_high)^2; the margin covers friction and the Coriolis terms.
    In simulations of drawn arms, inside and outside the ranges, the peak torque reached at
    most 0.96 of the sum (one joint; 0.2-0.8 of it on 3- and 6-joint arms).
    """
    arm = PlanarArm(params)
    gravity = np.abs(arm.gravity(np.zeros((1, arm.n)))[0])
    peak_acceleration = REFERENCE_SPAN * joint_limit_rad * (2 * math.pi * reference_band_hz[1]) ** 2
    need = gravity + arm.home.sum(axis=1) * peak_acceleration
    return tuple(float(x) for x in np.maximum(TORQUE_FLOOR_NM, TORQUE_MARGIN * need))


def _band(lo: float, hi: float, beyond: float, upper: float) -> list[tuple[float, float]]:
    """The non-empty bands outside [lo, hi], multiplicatively up to ``beyond`` past each edge."""
    bands = [(lo / beyond, lo), (hi, min(hi * beyond, upper))]
    return [(a, b) for a, b in bands if b > a]


def _draw(rng: np.random.Generator, name: str, lo: float, hi: float, size: int | None,
          outside: bool, beyond: float) -> np.ndarray:
    if not outside:
        return rng.uniform(lo, hi, size)
    bands = _band(lo, hi, beyond, _UPPER.get(name, math.inf))
    if not bands:
        raise ConfigError(f"{_describe(name, lo, hi)}: no room outside it to draw from")
    n = 1 if size is None else size
    side = rng.integers(len(bands), size=n)
    a, b = np.array(bands).T
    x = rng.uniform(a[side], b[side])
    return x if size is not None else x[0]


def draw_arms(k: int, joints: int, seed: int = 0, ranges: ArmRanges = ArmRanges(), outside: bool = False,
              beyond: float = 1.5) -> list[DrawnArm]:
    """Draw ``k`` arms of ``joints`` links, seeded: arm i depends on (seed, joints, i, outside) only.

    ``outside=False``: every parameter uniform in its range. ``outside=True``: every parameter
    outside its range, uniform in the band between the range's edge and ``beyond`` times past
    it (below: down to low / beyond, above: up to high x beyond; a side with no room, such as
    below a payload range starting at 0, is left out). Ids are ``arm-003-<digest>`` (or
    ``arm-out-003-<digest>``): the number, then six hex digits of a hash of the drawn values,
    so two different arms never share an id, even across seeds in one folder.
    """
    if int(k) != k or k < 1:
        raise ConfigError(f"number of arms must be a positive integer, got {k}")
    if int(joints) != joints or joints < 1:
        raise ConfigError(f"joints must be a positive integer, got {joints}")
    if not (math.isfinite(beyond) and beyond > 1):
        raise ConfigError(f"beyond must be a number > 1, got {beyond}")
    r = dict(ranges.items())
    if outside:
        _check_band(r["band_low_hz"], r["band_high_hz"], beyond)
    return [_draw_arm(i, int(joints), seed, r, outside, beyond) for i in range(int(k))]


def _draw_arm(i: int, n: int, seed: int, r: dict, outside: bool, beyond: float) -> DrawnArm:
    rng = np.random.default_rng([_ARM_STREAM, int(seed) & 0xFFFFFFFF, n, i, int(outside)])
    v = {name: _draw(rng, name, *r[name], n if name in _PER_LINK else None, outside, beyond) for name in r}
    mass, length = v["mass_kg"], v["length_m"]
    params = ArmParams(mass=_floats(mass), length=_floats(length), com=_floats(v["com_fraction"] * length),
                       inertia=_floats(mass * length**2 / 12), viscous=_floats(v["viscous"]),
                       coulomb=_floats(v["coulomb"]), payload=float(v["payload_kg"]))
    band = (float(v["band_low_hz"]), float(v["band_high_hz"]))
    with np.errstate(over="ignore", invalid="ignore"):  # (said below, in the ranges' terms)
        params = replace(params, armature=_floats(v["armature_ratio"] * PlanarArm(params).home_inertia()))
        limit = torque_limits_for(params, band)
    if not all(math.isfinite(x) for x in (*params.armature, *limit)):
        spans = ", ".join(f"{k} = ({r[k][0]:g}, {r[k][1]:g})" for k in ("mass_kg", "length_m", "payload_kg"))
        raise ConfigError(f"arm ranges {spans}: an arm drawn from them has torques beyond any number (a mass or a "
                          "length far too large)")
    bandwidth = float(v["bandwidth_rad_s"])
    digest = hashlib.sha256(json.dumps([params.as_dict(), bandwidth, band, limit], sort_keys=True).encode())
    arm_id = f"arm-{'out-' if outside else ''}{i:03d}-{digest.hexdigest()[:6]}"
    return DrawnArm(arm_id, params, bandwidth, band, limit)


def _floats(x: np.ndarray) -> tuple[float, ...]:
    return tuple(float(v) for v in x)

