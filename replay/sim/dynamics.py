"""Rigid-body model of a serial planar arm: D(q) q'' + C(q, q') q' + G(q) = tau - friction.

Every function takes a batch: ``q`` and ``qd`` have shape [B, n] (B runs, n joints), so many
runs are simulated at once. One link (n = 1) is the single joint of the paper.

The closed forms below come from the link centre-of-mass positions
``p_i = sum_j a[i, j] (cos theta_j, sin theta_j)`` with absolute angles ``theta = cumsum(q)``:

    D      = U (M * cos(dtheta) + diag(I)) U^T
    dD/dqm = U (M * -sin(dtheta) * S_m) U^T
    G      = g U (w * cos(theta))

where ``U[k, j] = [j >= k]``, ``M = sum_i m_i a_i a_i^T``, ``w = sum_i m_i a_i``,
``dtheta[j, j'] = theta_j - theta_j'`` and ``S_m[j, j'] = [m <= j] - [m <= j']``.
C comes from the Christoffel symbols of D, so D' - 2C is skew-symmetric by construction.
A payload at the tip of the last link is one more body in M and w, a point mass (no inertia of
its own) with lever ``a[tip, j] = l_j`` on every link. A geared joint's armature (its rotor
inertia seen through the gearbox) adds to D's diagonal: it turns with the joint, not the link.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

GRAVITY = 9.81


@dataclass(frozen=True)
class ArmParams:
    """Per-link physical parameters (SI units); tuples have one entry per link."""

    mass: tuple[float, ...] = (2.0,)
    length: tuple[float, ...] = (0.4,)
    com: tuple[float, ...] = (0.2,)  # distance from the joint to the link's centre of mass
    inertia: tuple[float, ...] = (2.0 * 0.4**2 / 12,)  # about the centre of mass
    viscous: tuple[float, ...] = (0.05,)  # N m s / rad
    coulomb: tuple[float, ...] = (0.1,)  # N m
    gravity: float = GRAVITY
    payload: float = 0.0  # kg: a point mass at the tip of the last link
    armature: tuple[float, ...] = ()  # kg m^2 per joint: reflected rotor inertia of a geared joint; () = none

    @classmethod
    def uniform(cls, joints: int, mass: float = 2.0, length: float = 0.4,
                viscous: float = 0.05, coulomb: float = 0.1, gravity: float = GRAVITY) -> "ArmParams":
        """n identical slender links (centre of mass mid-link, I = m l^2 / 12)."""
        n = int(joints)
        return cls(mass=(mass,) * n, length=(length,) * n, com=(length / 2,) * n,
                   inertia=(mass * length**2 / 12,) * n, viscous=(viscous,) * n,
                   coulomb=(coulomb,) * n, gravity=gravity)

    def without_friction(self) -> "ArmParams":
        n = len(self.mass)
        return ArmParams(self.mass, self.length, self.com, self.inertia, (0.0,) * n, (0.0,) * n, self.gravity,
                         self.payload, self.armature)

    def as_dict(self) -> dict:
        d = asdict(self)
        for key in ("payload", "armature"):  # older logs lack them: a default arm's JSON stays as it was
            if not any(np.atleast_1d(d[key])):
                del d[key]
        return d


@dataclass
class PlanarArm:
    """The arm model, with the constant matrices of the closed forms precomputed."""

    params: ArmParams = field(default_factory=ArmParams)
    coulomb_smoothing: float = 0.01  # rad/s: tanh(qd / eps) instead of sign(qd), so integration stays smooth

    def __post_init__(self) -> None:
        p = self.params
        n = len(p.mass)
        if not all(len(v) == n for v in (p.length, p.com, p.inertia, p.viscous, p.coulomb)) or \
                len(p.armature) not in (0, n):
            raise ValueError("every per-link parameter needs one value per link")
        self.n = n
        m = np.asarray(p.mass, float)
        a = np.zeros((n, n))  # a[i, j]: lever of joint j's link direction in link i's centre of mass
        for i in range(n):
            a[i, :i] = p.length[:i]
            a[i, i] = p.com[i]
        self.M = np.einsum("i,ij,ik->jk", m, a, a)
        self.w = m @ a
        if p.payload:  # a point mass at the tip: its lever along every link direction is the link's length
            tip = np.asarray(p.length, float)
            self.M = self.M + p.payload * np.outer(tip, tip)
            self.w = self.w + p.payload * tip
        self.I = np.diag(np.asarray(p.inertia, float))
        self.A = np.diag(np.asarray(p.armature, float)) if any(p.armature) else None  # None: no armature
        self.U = np.triu(np.ones((n, n)))
        step = np.triu(np.ones((n, n)))  # step[m, j] = [m <= j]
        self.S = step[:, :, None] - step[:, None, :]  # S[m, j, j']
        self.viscous = np.asarray(p.viscous, float)
        self.coulomb = np.asarray(p.coulomb, float)
        self.g = float(p.gravity)
        self.home = self.inertia(np.zeros((1, n)))[0]  # D at q = 0 (the arm stretched out); constant for one link

    # --- the model -------------------------------------------------------------------------
    def inertia(self, q: np.ndarray) -> np.ndarray:
        """D(q), shape [B, n, n]."""
        theta = np.cumsum(q, axis=-1)
        cos_dt = np.cos(theta[..., :, None] - theta[..., None, :])
        d = self.U @ (self.M * cos_dt + self.I) @ self.U.T
        return d if self.A is None else d + self.A

    def inertia_derivative(self, q: np.ndarray) -> np.ndarray:
        """dD/dq_m, shape [B, m, n, n]."""
        theta = np.cumsum(q, axis=-1)
        sin_dt = np.sin(theta[..., :, None] - theta[..., None, :])
        inner = -(self.M * sin_dt)[..., None, :, :] * self.S
        return self.U @ inner @ self.U.T

    def coriolis(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """C(q, qd) from the Christoffel symbols of D, shape [B, n, n]."""
        dD = self.inertia_derivative(q)
        t1 = np.einsum("...mkl,...m->...kl", dD, qd)
        t2 = np.einsum("...lkm,...m->...kl", dD, qd)
        t3 = np.einsum("...klm,...m->...kl", dD, qd)
        return 0.5 * (t1 + t2 - t3)

    def inertia_rate(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """dD/dt = sum_m dD/dq_m qd_m, shape [B, n, n]."""
        return np.einsum("...mkl,...m->...kl", self.inertia_derivative(q), qd)

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """G(q), shape [B, n]."""
        theta = np.cumsum(q, axis=-1)
        return self.g * (self.w * np.cos(theta)) @ self.U.T

    def friction(self, qd: np.ndarray) -> np.ndarray:
        """Viscous plus (smoothed) Coulomb friction torque opposing the motion."""
        return self.viscous * qd + self.coulomb * np.tanh(qd / self.coulomb_smoothing)

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """q'' for applied joint torques ``tau``, shape [B, n]."""
        rhs = tau - self.friction(qd) - self.gravity(q)
        if self.n == 1:  # one link: D is constant and C vanishes
            return rhs / self.home[0, 0]
        rhs = rhs - np.einsum("...kl,...l->...k", self.coriolis(q, qd), qd)
        return np.linalg.solve(self.inertia(q), rhs[..., None])[..., 0]

    def energy(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Kinetic plus potential energy (zero height at the base), shape [B]."""
        kinetic = 0.5 * np.einsum("...k,...kl,...l->...", qd, self.inertia(q), qd)
        potential = self.g * (self.w * np.sin(np.cumsum(q, axis=-1))).sum(-1)
        return kinetic + potential

    def home_inertia(self) -> np.ndarray:
        """Diagonal of D at q = 0 (arm stretched out): the inertia each joint's gains are tuned on."""
        return np.diag(self.home).copy()
