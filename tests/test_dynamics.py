"""Properties of the arm model that any correct D, C, G must have."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from replay import ArmParams, PlanarArm

links = st.integers(1, 3)
angles = st.lists(st.floats(-np.pi, np.pi), min_size=3, max_size=3)
speeds = st.lists(st.floats(-5, 5), min_size=3, max_size=3)
masses = st.lists(st.floats(0.2, 5.0), min_size=3, max_size=3)


def _arm(n, m):
    p = ArmParams.uniform(n)
    return PlanarArm(ArmParams(mass=tuple(m[:n]), length=p.length, com=tuple(0.3 * x for x in p.length),
                               inertia=tuple(mi * 0.01 for mi in m[:n]), viscous=p.viscous, coulomb=p.coulomb))


@given(links, angles, speeds, masses)
def test_inertia_symmetric_positive_definite(n, q, qd, m):
    D = _arm(n, m).inertia(np.array([q[:n]]))[0]
    np.testing.assert_allclose(D, D.T, atol=1e-12)
    assert np.linalg.eigvalsh(D).min() > 0


@given(links, angles, speeds, masses)
def test_inertia_rate_minus_twice_coriolis_is_skew(n, q, qd, m):
    arm = _arm(n, m)
    q, qd = np.array([q[:n]]), np.array([qd[:n]])
    N = (arm.inertia_rate(q, qd) - 2 * arm.coriolis(q, qd))[0]
    np.testing.assert_allclose(N, -N.T, atol=1e-9)
    x = np.random.default_rng(0).standard_normal(n)
    assert abs(x @ N @ x) < 1e-9


@given(links, angles, masses)
def test_derivatives_match_finite_differences(n, q, m):
    arm = _arm(n, m)
    q = np.array([q[:n]])
    eps = 1e-6
    potential = lambda q: arm.energy(q, np.zeros_like(q))  # noqa: E731
    dD = arm.inertia_derivative(q)[0]
    for k in range(n):
        dq = np.zeros(n)
        dq[k] = eps
        np.testing.assert_allclose((arm.inertia(q + dq) - arm.inertia(q - dq))[0] / (2 * eps), dD[k], atol=1e-6)
        np.testing.assert_allclose((potential(q + dq) - potential(q - dq)) / (2 * eps), arm.gravity(q)[:, k],
                                   rtol=1e-5, atol=1e-6)


ENERGY_TOLERANCE = 1e-6  # relative to the energy scale of the motion


@settings(max_examples=15, deadline=None)
@given(links, angles, speeds)
def test_energy_is_conserved_without_torque_and_friction(n, q0, qd0):
    arm = PlanarArm(ArmParams.uniform(n).without_friction())

    def f(_t, x):
        return np.concatenate([x[n:], arm.forward_dynamics(x[None, :n], x[None, n:], np.zeros((1, n)))[0]])

    sol = solve_ivp(f, (0, 2.0), np.array(q0[:n] + qd0[:n]), method="DOP853", rtol=1e-10, atol=1e-12)
    energy = arm.energy(sol.y[:n].T, sol.y[n:].T)
    scale = 1.0 + np.abs(energy).max() + arm.g * np.abs(arm.w).sum()
    assert np.abs(energy - energy[0]).max() < ENERGY_TOLERANCE * scale


def test_single_joint_closed_form():
    arm = PlanarArm(ArmParams())
    q = np.array([[0.3]])
    m, lc, inertia = 2.0, 0.2, 2.0 * 0.4**2 / 12
    np.testing.assert_allclose(arm.inertia(q)[0, 0, 0], m * lc**2 + inertia)
    np.testing.assert_allclose(arm.gravity(q)[0, 0], m * 9.81 * lc * np.cos(0.3))
    assert np.all(arm.coriolis(q, np.array([[2.0]])) == 0)


def test_friction_dissipates_energy():
    arm = PlanarArm(ArmParams.uniform(2))
    q, qd = np.array([[0.2, -0.4]]), np.array([[1.0, -2.0]])
    dt, e0 = 1e-4, arm.energy(q, qd)
    for _ in range(2000):
        qd = qd + dt * arm.forward_dynamics(q, qd, np.zeros((1, 2)))
        q = q + dt * qd
    assert arm.energy(q, qd)[0] < e0[0]


@given(links, angles, speeds, st.floats(0.1, 3.0))
def test_a_payload_is_a_point_mass_at_the_tip(n, q, qd, payload):
    """The same arm with the point mass folded into its last link (mass, centre of mass, inertia)."""
    p = ArmParams.uniform(n)
    m, l, c, inertia = p.mass[-1], p.length[-1], p.com[-1], p.inertia[-1]
    c2 = (m * c + payload * l) / (m + payload)
    folded = ArmParams(mass=p.mass[:-1] + (m + payload,), length=p.length, com=p.com[:-1] + (c2,),
                       inertia=p.inertia[:-1] + (inertia + m * (c - c2) ** 2 + payload * (l - c2) ** 2,),
                       viscous=p.viscous, coulomb=p.coulomb)
    q, qd = np.array([q[:n]]), np.array([qd[:n]])
    a, b = PlanarArm(ArmParams(**{**p.as_dict(), "payload": payload})), PlanarArm(folded)
    np.testing.assert_allclose(a.inertia(q), b.inertia(q), atol=1e-12)
    np.testing.assert_allclose(a.gravity(q), b.gravity(q), atol=1e-12)
    np.testing.assert_allclose(a.coriolis(q, qd), b.coriolis(q, qd), atol=1e-12)


@settings(max_examples=10, deadline=None)
@given(links, angles, speeds)
def test_armature_adds_to_the_diagonal_and_conserves_energy(n, q0, qd0):
    armature = tuple(0.05 * (k + 1) for k in range(n))
    arm = PlanarArm(ArmParams(**{**ArmParams.uniform(n).without_friction().as_dict(), "armature": armature,
                                 "payload": 0.5}))
    without = PlanarArm(ArmParams(**{**ArmParams.uniform(n).as_dict(), "payload": 0.5}))
    q = np.array([q0[:n]])
    np.testing.assert_allclose(arm.inertia(q) - without.inertia(q), np.diag(armature)[None], atol=1e-12)

    def f(_t, x):
        return np.concatenate([x[n:], arm.forward_dynamics(x[None, :n], x[None, n:], np.zeros((1, n)))[0]])

    sol = solve_ivp(f, (0, 2.0), np.array(q0[:n] + qd0[:n]), method="DOP853", rtol=1e-10, atol=1e-12)
    energy = arm.energy(sol.y[:n].T, sol.y[n:].T)
    scale = 1.0 + np.abs(energy).max() + arm.g * np.abs(arm.w).sum()
    assert np.abs(energy - energy[0]).max() < ENERGY_TOLERANCE * scale
