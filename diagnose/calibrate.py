"""``jointdiag calibrate``: fit a model's normal part to the robot in front of it, from its normal logs.

No labels are needed: the logs are taken as normal operation. What depends on the robot is
refitted, nothing that carries the class, and the network's weights are kept:

- the torque model (the whole arm's inverse dynamics) and so the residual channels;
- the normalisation of the robot-dependent channels (``preprocess.ROBOT_SCALED``); the
  position channels keep the training statistics (re-standardising them on a few minutes of
  one robot's trajectories would move a sensor stuck at 0.3 rad onto one reading 0);
- the health check: the robot's normal windows in the network's last feature view, and the
  threshold for the false-alarm rate asked.

The t-SNE reference maps are of the training windows in the network's feature space and stay
as they are; the robot's windows are placed into them through its calibrated input.

Each log is split in time: its first 70 % fits, its last 30 % is held out for the threshold.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from replay import CLASS_LABELS, NORMAL_CLASS, ConfigError, Resampled

from .dataset import LogSet, load_windows
from .diagnoser import Diagnoser
from .embeddings import network_features
from .health import HealthModel, health_view
from .kinds import DEFAULT_FALSE_ALARMS_PER_HOUR
from .preprocess import Normalizer, Preprocessor, TorqueModel

FIT_SHARE = 0.7  # of each log, in time; the rest is held out
MIN_HELD_OUT_WINDOWS = 100  # the threshold's tail is fitted on the top 10 % of these: >= 10 points
FAULTY_SHARE = 0.5  # a log the calibrated network reads as one fault for more than half its windows is refused


def _time_slice(res: Resampled, a: float, b: float) -> Resampled:
    m = len(res.time_ns)
    sl = slice(int(a * m), int(b * m))
    return Resampled(res.time_ns[sl], res.rate_hz, res.names, {k: v[sl] for k, v in res.signals.items()},
                     res.valid[sl], res.labels[sl], [])


def _part(data: LogSet, a: float, b: float) -> LogSet:
    return dataclasses.replace(data, logs=[_time_slice(r, a, b) for r in data.logs])


def _check_logs(diag: Diagnoser, data: LogSet) -> None:
    names = {tuple(r.names) for r in data.logs}
    if len(names) > 1:
        raise ConfigError("the calibration logs are of different joint sets ("
                          + "; ".join(",".join(n) for n in sorted(names)) + "); calibrate one robot at a time")
    for f, res, rate in zip(data.files, data.logs, data.source_rate_hz):
        if rate < 0.5 * diag.rate_hz:
            raise ConfigError(f"the log runs at {rate:.1f} Hz, the model at {diag.rate_hz:g} Hz: too coarse to "
                              "resample (it would invent signal); train a model at the log's rate", f)
        truth = res.labels[res.labels >= 0]
        faulty = truth[truth != NORMAL_CLASS]
        if len(faulty):
            raise ConfigError(f"its ground truth shows {CLASS_LABELS[int(np.bincount(faulty).argmax())]}; "
                              "calibrate on logs of normal operation only", f)


def calibrate(diag: Diagnoser, data: LogSet, false_alarms_per_hour: float = DEFAULT_FALSE_ALARMS_PER_HOUR,
              ) -> tuple[Diagnoser, dict]:
    """The model fitted to the robot of ``data`` (its normal logs, read by :func:`load_calibration`), and a report."""
    if not false_alarms_per_hour > 0:
        raise ConfigError(f"--false-alarms-per-hour must be > 0, got {false_alarms_per_hour}")
    _check_logs(diag, data)
    if not Preprocessor.uses_torque(diag.channels):
        raise ConfigError(f"a {diag.input_name}-input model has no normal part to calibrate; train a multi-input one")
    fit, held = _part(data, 0.0, FIT_SHARE), _part(data, FIT_SHARE, 1.0)
    torque = TorqueModel.fit(fit.logs)
    x_fit = fit.windows(lambda r: torque, labelled_only=False).x
    x_held = held.windows(lambda r: torque, labelled_only=False).x
    joints = len(data.logs[0].names)
    need = MIN_HELD_OUT_WINDOWS * joints
    if len(x_held) < need:
        seconds = (MIN_HELD_OUT_WINDOWS / (1 - FIT_SHARE) * data.stride + diag.window) / diag.rate_hz
        raise ConfigError(f"{data.files[0] if len(data) == 1 else f'{len(data)} logs'}: too little normal operation "
                          f"to calibrate on: {len(x_held) // joints} held-out windows a joint, at least "
                          f"{MIN_HELD_OUT_WINDOWS} are needed (about {seconds / 60:.1f} min of usable normal "
                          "operation), because the false-alarm threshold is fitted on them")
    robot = Normalizer.fit(x_fit)
    pre = Preprocessor(diag.channels, torque, diag.preprocess.normalizer.with_robot(robot, diag.preprocess.input_channels))
    proba_fit, feats_fit = network_features(diag.classifier, pre(x_fit))
    proba_held, feats_held = network_features(diag.classifier, pre(x_held))
    health = HealthModel.fit(health_view(feats_fit), health_view(feats_held), diag.rate_hz, diag.replay_stride,
                             false_alarms_per_hour)
    _refuse_faulty_logs(diag, data, pre)
    report = {"files": [str(f) for f in data.files], "hashes": list(data.hashes), "joints": list(data.logs[0].names),
              "seconds": float(sum(len(r.time_ns) for r in data.logs) / diag.rate_hz),
              "windows": {"fit": int(len(x_fit)), "held_out": int(len(x_held))},
              "threshold": health.threshold, "false_alarms_per_hour": false_alarms_per_hour,
              "held_out_normal_verdicts": float((health.score(health_view(feats_held)) <= health.threshold).mean()),
              "held_out_network_normal": float((proba_held.argmax(1) == NORMAL_CLASS).mean()),
              "base_model": diag.identity, "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    calibrated = dataclasses.replace(diag, preprocess=pre, health=health, calibration=report,
                                     created=report["created"])
    return calibrated, report


def load_calibration(diag: Diagnoser, logs, progress: bool = True, **read_options) -> LogSet:
    """The robot's normal logs at the model's rate, windowed as logs are diagnosed (the replay stride)."""
    return load_windows(logs, diag.input_name, diag.window, diag.replay_stride, rate_hz=diag.rate_hz,
                        progress=progress, labelled=False, **read_options)


def _refuse_faulty_logs(diag: Diagnoser, data: LogSet, pre: Preprocessor) -> None:
    """A log the calibrated network reads as one fault for much of its length shows a fault: refuse it."""
    for r, f in enumerate(data.files):
        ws = data.windows(lambda _: pre.torque, runs=[r], labelled_only=False)
        cls = diag.classifier.predict_proba(pre(ws.x)).argmax(1)
        faulty = cls[cls != NORMAL_CLASS]
        if len(faulty) > FAULTY_SHARE * len(cls):
            top = int(np.bincount(faulty).argmax())
            joint = data.logs[r].names[int(np.bincount(ws.joint[cls == top]).argmax())]
            raise ConfigError(f"reads as {CLASS_LABELS[top]} on {joint} in {100 * np.mean(cls == top):.0f} % of its "
                              "windows; calibrate on logs of normal operation only", f)
