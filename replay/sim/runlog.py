"""Simulated runs as ros2 MCAP logs, the way a robot would record them.

Topics:
  /joint_states              sensor_msgs/msg/JointState   what the sensors read (position, velocity)
                                                          and the torque the actuator delivers (effort)
  /joint_command             sensor_msgs/msg/JointState   the controller's reference (position, velocity)
                                                          and its torque command (effort)
  /jointdiag/ground_truth    diagnostic_msgs/msg/DiagnosticArray
                                                          the true health of every joint, sent at the
                                                          start and whenever it changes (at the onset)
Metadata record ``jointdiag.run``: every simulation parameter and the seed, as strings; for a
drawn arm (``draw_arms``) also its ``arm_id``, ``payload_kg`` and ``reference_band_hz``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from mcap.writer import LIBRARY_IDENTIFIER
from mcap_ros2._dynamic import serialize_dynamic

from ..faults import NORMAL, Fault, get_fault
from ..mcap import msgdefs
from ..mcap.cdr import JointStateLayout, encode_joint_states
from ..mcap.writer import Event, Stream, write_mcap
from ..topics import COMMAND_TOPIC, GROUND_TRUTH_TOPIC, JOINT_STATES_TOPIC, RUN_METADATA
from ..version import __version__
from .dynamics import ArmParams
from .simulate import RunSpec, SimulatedRuns, SimulationConfig

HARDWARE_ID = "jointdiag-sim"

_encode_diagnostics = serialize_dynamic(msgdefs.DIAGNOSTIC_ARRAY_TYPE,
                                        msgdefs.DIAGNOSTIC_ARRAY)[msgdefs.DIAGNOSTIC_ARRAY_TYPE]


def run_metadata(config: SimulationConfig, spec: RunSpec) -> dict[str, str]:
    """Everything needed to regenerate the run, as the string map MCAP metadata holds.

    The keys of drawn arms (arm_id, payload_kg, reference_band_hz) are written for every run
    on a drawn arm (a non-empty ``arm_id``) and wherever a value differs from its default; a
    run of the default arm leaves them out, so its file stays byte-identical to older versions.
    A reader takes a missing key as its default (``arm_id`` "": the default arm).
    """
    f = spec.fault
    meta = {
        "run_id": spec.run_id, "run_index": str(spec.index),
        "fault_id": f.id, "fault_name": f.name, "fault_joint": config.joint_names[spec.fault_joint],
        "onset_s": repr(float(spec.onset_s)),
        "rho": repr(f.rho), "f_a": repr(f.f_a), "lambda": repr(f.lam), "f_b": repr(f.f_b),
        **({"dead_zone": repr(f.dead_zone)} if f.dead_zone else {}),
        **({"burst_std": repr(f.burst_std)} if f.burst_std else {}),
        "snr_db": repr(float(config.snr_db)), "rate_hz": repr(float(config.rate_hz)),
        "duration_s": repr(float(config.duration_s)), "integration_hz": repr(float(config.integration_hz)),
        "joints": str(config.joints), "joint_names": ",".join(config.joint_names),
        "joint_limit_rad": repr(config.joint_limit_rad), "torque_limit": _torque_limit_text(config.torque_limit),
        "bandwidth_rad_s": repr(config.bandwidth_rad_s), "start_time_ns": str(config.start_time_ns),
        "arm": json.dumps(config.arm_params.as_dict(), sort_keys=True),
        "controller": "PD + gravity compensation", "reference": "random multi-sine",
        "seed": str(spec.seed), "generator": "jointdiag simulate", "version": __version__,
    }
    drawn = _drawn_arm_keys(config)
    meta.update({k: v for k, v in drawn.items() if config.arm_id or v != _DEFAULT_DRAWN_ARM_KEYS[k]})
    return meta


def _torque_limit_text(limit: float | tuple[float, ...]) -> str:
    """One limit as a number (as older logs have it), one per joint as a JSON list."""
    return repr(limit) if isinstance(limit, (int, float)) else json.dumps([float(x) for x in limit])


def _drawn_arm_keys(config: SimulationConfig) -> dict[str, str]:
    return {"arm_id": config.arm_id, "payload_kg": repr(float(config.arm_params.payload)),
            "reference_band_hz": json.dumps([float(x) for x in config.reference_band_hz])}


_DEFAULT_DRAWN_ARM_KEYS = _drawn_arm_keys(SimulationConfig())


def config_from_metadata(meta: dict[str, str]) -> tuple[SimulationConfig, RunSpec]:
    """Inverse of :func:`run_metadata`: the config and spec that regenerate a logged run."""
    arm = json.loads(meta["arm"])
    arm = ArmParams(**{k: tuple(v) if isinstance(v, list) else v for k, v in arm.items()})
    limit = json.loads(meta["torque_limit"])
    band = meta.get("reference_band_hz", _DEFAULT_DRAWN_ARM_KEYS["reference_band_hz"])
    config = SimulationConfig(
        duration_s=float(meta["duration_s"]), rate_hz=float(meta["rate_hz"]), snr_db=float(meta["snr_db"]),
        joints=int(meta["joints"]), integration_hz=float(meta["integration_hz"]),
        joint_limit_rad=float(meta["joint_limit_rad"]),
        torque_limit=tuple(limit) if isinstance(limit, list) else float(limit),
        bandwidth_rad_s=float(meta["bandwidth_rad_s"]), start_time_ns=int(meta["start_time_ns"]), arm=arm,
        reference_band_hz=tuple(json.loads(band)), arm_id=meta.get("arm_id", ""))
    if meta["fault_id"] == "custom":
        fault = Fault("custom", "custom", "custom parameters", rho=float(meta["rho"]), f_a=float(meta["f_a"]),
                      lam=float(meta["lambda"]), f_b=float(meta["f_b"]), dead_zone=float(meta.get("dead_zone", 0)),
                      burst_std=float(meta.get("burst_std", 0)))
    else:
        fault = get_fault(meta["fault_id"])
    spec = RunSpec(fault=fault, fault_joint=config.joint_names.index(meta["fault_joint"]),
                   onset_s=float(meta["onset_s"]), seed=int(meta["seed"]), index=int(meta["run_index"]))
    return config, spec


def _ground_truth(config: SimulationConfig, spec: RunSpec, time_ns: int, faulty: bool) -> bytes:
    status = []
    for j, name in enumerate(config.joint_names):
        fault = spec.fault if faulty and j == spec.fault_joint else NORMAL
        status.append({
            "level": 0 if fault.is_normal and fault.id == NORMAL.id else 2,
            "name": name, "message": fault.label, "hardware_id": HARDWARE_ID,
            "values": [{"key": k, "value": v} for k, v in (
                ("fault_id", fault.id), ("rho", repr(fault.rho)), ("f_a", repr(fault.f_a)),
                ("lambda", repr(fault.lam)), ("f_b", repr(fault.f_b)),
                ("onset_s", repr(float(spec.onset_s)) if fault is spec.fault else ""))],
        })
    stamp = {"sec": time_ns // 1_000_000_000, "nanosec": time_ns % 1_000_000_000}
    return _encode_diagnostics({"header": {"stamp": stamp, "frame_id": ""}, "status": status})


def write_run_log(path: str | Path, runs: SimulatedRuns, b: int) -> None:
    """Write run ``b`` of a simulated batch to ``path`` (atomically)."""
    config, spec = runs.config, runs.specs[b]
    t0 = config.start_time_ns
    time_ns = t0 + np.round(runs.time_s * 1e9).astype(np.int64)
    layout = JointStateLayout.build(config.joint_names)
    js = encode_joint_states(layout, time_ns, runs.position[b], runs.velocity[b], runs.effort[b])
    cmd = encode_joint_states(layout, time_ns, runs.reference[b], runs.reference_velocity[b], runs.command[b])
    js_type, js_text = msgdefs.JOINT_STATE_TYPE, msgdefs.JOINT_STATE
    gt_type, gt_text = msgdefs.DIAGNOSTIC_ARRAY_TYPE, msgdefs.DIAGNOSTIC_ARRAY
    onset_ns = t0 + int(round(spec.onset_s * 1e9))
    events = [Event(GROUND_TRUTH_TOPIC, gt_type, gt_text, t0, _ground_truth(config, spec, t0, spec.onset_s <= 0))]
    if 0 < spec.onset_s and onset_ns <= time_ns[-1] and not spec.fault.is_normal:
        events.append(Event(GROUND_TRUTH_TOPIC, gt_type, gt_text, onset_ns,
                            _ground_truth(config, spec, onset_ns, True)))
    write_mcap(path, time_ns,
               [Stream(JOINT_STATES_TOPIC, js_type, js_text, js), Stream(COMMAND_TOPIC, js_type, js_text, cmd)],
               events, metadata={RUN_METADATA: run_metadata(config, spec)},
               library=f"jointdiag/{__version__} {LIBRARY_IDENTIFIER}")

