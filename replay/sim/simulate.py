"""The closed loop of the paper's Fig. 1, for many runs at once.

    reference r(t) ──► PD + gravity compensation ──► saturation ──► actuator fault ──► arm
         ▲                   ▲ (faulty reading y)                  rho*tau + f_a        │
         └───────────────────┴──────────── sensor fault y = lambda*x + f_b ◄────────────┘

Controller: PD with gravity compensation computed from the (possibly faulty) reading.
With exact gravity compensation PD is asymptotically stable for set-points and, unlike PID,
has no integrator that winds up when a stuck or dead sensor opens the loop (F8, F9): the
signature of each fault stays the one the paper's equations give.

Integration: semi-implicit (symplectic) Euler at ``integration_hz`` (>= 1 kHz), the control
law held constant over each step, samples taken every ``integration_hz / rate_hz`` steps.
Gains are tuned per joint on the inertia at the home pose: a critically damped 30 rad/s loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from .dynamics import ArmParams, PlanarArm
from ..errors import ConfigError
from ..faults import BURST_GAP_S, BURST_S, NORMAL, Fault

MULTISINE_COMPONENTS = 4
WARMUP_S = 0.5  # of the closed loop before a log starts: 6 time constants at 12.5 rad/s, half the slowest range
MULTISINE_FREQ_HZ = (0.05, 0.5)  # the default reference band
REFERENCE_SPAN = 0.8  # the reference never comes closer than 20 % of the range to a joint limit
# The PD loop's bandwidth times the integration step, at most: the semi-implicit Euler of a critically damped
# loop rings near 1 (a 1-joint arm at 1000 rad/s chattered at its torque limit), and a long chain's inertia runs
# its loop up to (1 + r) / r times stiffer than tuned (README, geared joints): drawn 6-joint arms at 1 kHz
# chattered from 170-250 rad/s, none at 150 or below. 100 rad/s at the default 1 kHz.
MAX_LOOP_STEP = 0.1


# The settings that must be positive, as a message names them.
POSITIVE = {"duration_s": "the duration (s)", "rate_hz": "the rate (Hz)", "integration_hz": "the integration rate (Hz)",
            "bandwidth_rad_s": "the controller's bandwidth (rad/s)"}


@dataclass(frozen=True)
class SimulationConfig:
    """Settings shared by every run of one batch (one arm: ``draw_arms`` gives many)."""

    duration_s: float = 40.0
    rate_hz: float = 100.0
    snr_db: float = 10.0
    joints: int = 1
    integration_hz: float = 1000.0
    joint_limit_rad: float = math.pi / 2
    torque_limit: float | tuple[float, ...] = 60.0  # N m, one for all joints or one per joint
    bandwidth_rad_s: float = 30.0
    start_time_ns: int = 1_700_000_000 * 10**9  # a fixed epoch keeps files byte-identical
    arm: ArmParams | None = None  # None: ArmParams.uniform(joints)
    reference_band_hz: tuple[float, float] = MULTISINE_FREQ_HZ  # the multi-sine's frequencies are drawn in it
    arm_id: str = ""  # which drawn arm (``draw_arms``); empty for the default arm

    def __post_init__(self) -> None:
        for name in POSITIVE:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(f"{POSITIVE[name]} must be a positive number, got {value}")
        if self.rate_hz > self.integration_hz:
            raise ConfigError(f"rate {self.rate_hz:g} Hz is above the integration rate {self.integration_hz:g} Hz")
        if self.integration_hz < 1000:
            raise ConfigError(f"integration rate must be >= 1000 Hz, got {self.integration_hz:g}")
        if self.bandwidth_rad_s * self.dt > MAX_LOOP_STEP:
            raise ConfigError(f"the controller's bandwidth {self.bandwidth_rad_s:g} rad/s is too fast for the "
                              f"integration step of {self.dt * 1e3:g} ms: at most {MAX_LOOP_STEP / self.dt:g} rad/s")
        if not isinstance(self.snr_db, (int, float)) or math.isnan(self.snr_db):
            raise ConfigError(f"SNR must be a number in dB (or inf for no noise), got {self.snr_db!r}")
        if int(self.joints) != self.joints or self.joints < 1:
            raise ConfigError(f"joints must be a positive integer, got {self.joints}")
        if self.samples < 2:
            raise ConfigError(f"duration {self.duration_s:g} s at {self.rate_hz:g} Hz gives fewer than 2 samples")
        if self.arm is not None and len(self.arm.mass) != self.joints:
            raise ConfigError(f"arm has {len(self.arm.mass)} links but joints = {self.joints}")
        limits = np.atleast_1d(np.asarray(self.torque_limit, float))
        if limits.ndim != 1 or len(limits) not in (1, self.joints) or not np.all(np.isfinite(limits) & (limits > 0)):
            raise ConfigError(f"torque limit must be one positive number or one per joint, got {self.torque_limit}")
        band = tuple(self.reference_band_hz)
        if len(band) != 2 or not all(math.isfinite(x) for x in band) or not 0 < band[0] < band[1]:
            raise ConfigError(f"reference band must be (low, high) with 0 < low < high Hz, got {band}")

    @property
    def samples(self) -> int:
        return int(round(self.duration_s * self.rate_hz))

    @property
    def substeps(self) -> int:
        """Integration steps per output sample."""
        return int(math.ceil(self.integration_hz / self.rate_hz - 1e-9))

    @property
    def dt(self) -> float:
        return 1.0 / (self.rate_hz * self.substeps)

    @property
    def torque_limits(self) -> np.ndarray:
        """The torque limit of each joint, [J]."""
        return np.broadcast_to(np.asarray(self.torque_limit, float), (self.joints,)).copy()

    @property
    def arm_params(self) -> ArmParams:
        return self.arm if self.arm is not None else ArmParams.uniform(self.joints)

    @property
    def joint_names(self) -> list[str]:
        return [f"joint_{i + 1}" for i in range(self.joints)]


@dataclass(frozen=True)
class RunSpec:
    """What makes one run: its fault, where and when it starts, and its seed."""

    fault: Fault = NORMAL
    fault_joint: int = 0  # 0-based joint index
    onset_s: float = 0.0
    seed: int = 0
    index: int = 0  # the number in the file name

    @property
    def run_id(self) -> str:
        return f"{self.fault.id}-{self.fault.slug}-{self.index:04d}"


def run_seed(batch_seed: int, fault_id: str, index: int) -> int:
    """The seed of one run, derived from the batch seed, its fault and its number."""
    key = [int(batch_seed) & 0xFFFFFFFF, sum(ord(c) << (8 * i) for i, c in enumerate(fault_id)), int(index)]
    return int(np.random.SeedSequence(key).generate_state(1, np.uint64)[0] >> np.uint64(1))


@dataclass
class SimulatedRuns:
    """Recorded signals of B runs, each [B, N, J]; ``time_s`` is [N]."""

    config: SimulationConfig
    specs: list[RunSpec]
    time_s: np.ndarray
    position: np.ndarray  # sensor reading y_q (+ noise)
    velocity: np.ndarray  # sensor reading y_qd (+ noise)
    effort: np.ndarray  # delivered torque rho*dz(tau) + f_a (+ noise)
    command: np.ndarray  # controller output tau after saturation (no noise: it is digital)
    reference: np.ndarray
    reference_velocity: np.ndarray
    true_position: np.ndarray = field(repr=False, default=None)  # the arm's real angle, for tests and plots

    def __len__(self) -> int:
        return len(self.specs)


def _reference_params(rng: np.random.Generator, joints: int, limit: float, band_hz: tuple[float, float]):
    """Random multi-sine: centre, amplitudes, frequencies (Hz, in ``band_hz``) and phases, [J] and [J, K]."""
    k = MULTISINE_COMPONENTS
    span = REFERENCE_SPAN * limit
    centre = rng.uniform(-0.25, 0.25, joints) * span
    weights = rng.dirichlet(np.ones(k), joints)
    amplitude = weights * (span - np.abs(centre))[:, None]
    freq = rng.uniform(*band_hz, (joints, k))
    phase = rng.uniform(0, 2 * np.pi, (joints, k))
    return centre, amplitude, freq, phase


def _reference(t: np.ndarray, centre, amplitude, freq, phase):
    """r and r' at times t [T] for parameters [B, J, K]: arrays [T, B, J]."""
    w = 2 * np.pi * freq
    arg = w[None] * t[:, None, None, None] + phase[None]
    r = centre[None] + (amplitude[None] * np.sin(arg)).sum(-1)
    rd = (amplitude[None] * w[None] * np.cos(arg)).sum(-1)
    return r, rd


def _fault_arrays(specs: list[RunSpec], joints: int, active: np.ndarray):
    """rho, f_a, lambda, f_b, dead zone, burst std per run and joint, [B, J], with the fault where ``active``."""
    arrays = {name: np.full((len(specs), joints), base) for name, base in
              (("rho", 1.0), ("f_a", 0.0), ("lam", 1.0), ("f_b", 0.0), ("dead_zone", 0.0), ("burst_std", 0.0))}
    for b, spec in enumerate(specs):
        if active[b]:
            for name in arrays:
                arrays[name][b, spec.fault_joint] = getattr(spec.fault, name)
    return tuple(arrays.values())


def _bursts(specs: list[RunSpec], rngs: list[np.random.Generator], samples: int, rate_hz: float,
            joints: int) -> np.ndarray | None:
    """[N, B, J] unit white noise inside each noise-burst run's bursts (zero elsewhere); None without one."""
    if not any(s.fault.burst_std for s in specs):
        return None
    out = np.zeros((samples, len(specs), joints))
    t = np.arange(samples) / rate_hz
    for b, (spec, rng) in enumerate(zip(specs, rngs)):
        if spec.fault.burst_std:
            starts = np.cumsum(rng.exponential(BURST_GAP_S, int(t[-1] / BURST_GAP_S * 2) + 10))
            last = np.searchsorted(starts, t, side="right") - 1  # the latest burst started by each sample
            inside = (last >= 0) & (t - starts[np.maximum(last, 0)] < BURST_S)
            out[inside, b, spec.fault_joint] = rng.standard_normal(int(inside.sum()))
    return out


def check_specs(config: SimulationConfig, specs: list[RunSpec]) -> None:
    for spec in specs:
        if not 0 <= spec.fault_joint < config.joints:
            raise ConfigError(f"fault joint {spec.fault_joint + 1} is not one of the {config.joints} joints")
        if not (math.isfinite(spec.onset_s) and spec.onset_s >= 0):
            raise ConfigError(f"onset must be >= 0 s, got {spec.onset_s}")
        if spec.onset_s >= config.duration_s and not spec.fault.is_normal:
            raise ConfigError(f"onset {spec.onset_s:g} s is at or after the end of a {config.duration_s:g}-s run: "
                              "its log would hold no fault")


def _pd_gains(arm: PlanarArm, bandwidth_rad_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Kp, Kd per joint: a critically damped loop at ``bandwidth_rad_s`` on the home-pose inertia."""
    d_home = arm.home_inertia()
    return bandwidth_rad_s**2 * d_home, 2 * bandwidth_rad_s * d_home


def _hard_stops(q: np.ndarray, qd: np.ndarray, limit: float) -> tuple[np.ndarray, np.ndarray]:
    """A joint past its limit halts there: clipped, with no velocity further into the stop."""
    hit_hi, hit_lo = q > limit, q < -limit
    if hit_hi.any() or hit_lo.any():
        q = np.clip(q, -limit, limit)
        qd = np.where(hit_hi, np.minimum(qd, 0.0), np.where(hit_lo, np.maximum(qd, 0.0), qd))
    return q, qd


def simulate_runs(config: SimulationConfig, specs: list[RunSpec]) -> SimulatedRuns:
    """Simulate every run in ``specs`` at once and return the recorded signals."""
    check_specs(config, specs)
    # A run whose fault starts mid-run is simulated beside its healthy twin (its seed, no fault), whose
    # signals set its noise level: the sensors' noise is theirs, not the fault's, before and after the onset.
    twins = [b for b, s in enumerate(specs) if not s.fault.is_normal and s.onset_s > 0]
    every = list(specs) + [replace(specs[b], fault=NORMAL, onset_s=0.0) for b in twins]
    rngs = [np.random.default_rng(spec.seed) for spec in every]
    arrays = _integrate(config, every, rngs)
    level = list(range(len(specs)))
    for k, b in enumerate(twins):
        level[b] = len(specs) + k
    _add_noise(arrays, rngs[:len(specs)], config.snr_db, level)
    if twins:  # a copy: a view would keep the twins' rows alive with the runs
        arrays = {name: a[:len(specs)].copy() for name, a in arrays.items()}
    return SimulatedRuns(config=config, specs=list(specs), time_s=np.arange(config.samples) / config.rate_hz,
                         **arrays)


def _integrate(config: SimulationConfig, specs: list[RunSpec], rngs: list[np.random.Generator]) -> dict:
    """The runs' clean signals, {name: [B, N, J]}: the closed loop integrated, every run at once."""
    arm = PlanarArm(config.arm_params)
    B, J, N, sub, dt = len(specs), config.joints, config.samples, config.substeps, config.dt
    limit, tau_max = config.joint_limit_rad, config.torque_limits
    kp, kd = _pd_gains(arm, config.bandwidth_rad_s)

    ref = [_reference_params(rng, J, limit, config.reference_band_hz) for rng in rngs]
    centre, amplitude, freq, phase = (np.stack([p[i] for p in ref]) for i in range(4))

    # Fault parameters change at most once per run (at its onset step): swap arrays then.
    onset_step = np.array([int(math.ceil(s.onset_s / dt - 1e-9)) for s in specs])
    change_steps = set(onset_step.tolist()) - {0}  # a set: looked up at every step

    out = {name: np.empty((N, B, J)) for name in
           ("position", "velocity", "effort", "command", "reference", "reference_velocity", "true_position")}

    def control(yq, yqd, r, rd):  # PD + gravity compensation on the reading, within the torque limits
        return np.clip(kp * (r - yq) + kd * (rd - yqd) + arm.gravity(yq), -tau_max, tau_max)

    def integrate(q, qd, delivered):
        qd = qd + dt * arm.forward_dynamics(q, qd, delivered)
        return _hard_stops(q + dt * qd, qd, limit)

    # The loop runs WARMUP_S before the log starts, healthy, so that a log opens in its steady state
    # (started on the reference, the first 0.15 s of every log were a transient no torque model knows).
    warm = int(round(WARMUP_S / dt))
    r_w, rd_w = _reference((np.arange(warm) - warm) * dt, centre, amplitude, freq, phase)
    q, qd = r_w[0].copy(), rd_w[0].copy()
    for i in range(warm):
        q, qd = integrate(q, qd, control(q, qd, r_w[i], rd_w[i]))
    block = 100  # samples per block of precomputed reference
    step = 0
    params = _fault_arrays(specs, J, onset_step <= 0)
    bursts = _bursts(specs, rngs, N, config.rate_hz, J)  # held over the substeps of a sample
    dead_zones = any(s.fault.dead_zone for s in specs)
    for j0 in range(0, N, block):
        j1 = min(N, j0 + block)
        t = np.arange(j0 * sub, j1 * sub) * dt
        r_blk, rd_blk = _reference(t, centre, amplitude, freq, phase)
        for i in range(len(t)):
            if step in change_steps:
                params = _fault_arrays(specs, J, onset_step <= step)
            rho, f_a, lam, f_b, dead_zone, burst_std = params
            yq = lam * q + f_b
            if bursts is not None:
                yq = yq + burst_std * bursts[j0 + i // sub]
            yqd = lam * qd
            r, rd = r_blk[i], rd_blk[i]
            tau = control(yq, yqd, r, rd)
            if dead_zones:
                tau_out = np.sign(tau) * np.maximum(np.abs(tau) - dead_zone, 0.0)
            else:
                tau_out = tau
            delivered = rho * tau_out + f_a
            if i % sub == 0:
                k = j0 + i // sub
                out["position"][k] = yq
                out["velocity"][k] = yqd
                out["effort"][k] = delivered
                out["command"][k] = tau
                out["reference"][k] = r
                out["reference_velocity"][k] = rd
                out["true_position"][k] = q
            q, qd = integrate(q, qd, delivered)
            step += 1

    return {name: np.ascontiguousarray(a.transpose(1, 0, 2)) for name, a in out.items()}


def _add_noise(arrays: dict, rngs: list[np.random.Generator], snr_db: float, level: list[int]) -> None:
    """White Gaussian noise at ``snr_db`` on what the sensors and the actuator report of each run ``b`` of
    ``rngs``, its signal power the variance (per joint and channel) of run ``level[b]``'s clean signal.

    A run's own level, or its healthy twin's where its fault starts mid-run: over the whole run an F8
    onset run had three times the effort noise before its onset (the health check flagged it), and over
    the part before the onset a few seconds of the slow reference gave 0.6-0.85 times a normal run's.
    A constant signal (a stuck sensor, a dead actuator, from the start) gets no noise, so F8 reads
    exactly 0.3, F9 exactly 0 and F3 delivers exactly 30 N m.
    """
    if math.isinf(snr_db) and snr_db > 0:
        return
    scale = 10.0 ** (-snr_db / 20.0)
    for b, rng in enumerate(rngs):
        for name in ("position", "velocity", "effort"):
            clean, of = arrays[name][b], arrays[name][level[b]]
            std = of.std(axis=0) * scale
            std[std < 1e-12 * (1 + np.abs(of).max(axis=0))] = 0.0  # constants stay exact
            arrays[name][b] = clean + rng.standard_normal(clean.shape) * std
