"""``jointdiag calibrate``: fit a model's normal part to the robot in front of it, from its normal logs.

No labels are needed: the logs are taken as normal operation. What depends on the robot is
refitted, nothing that carries the class, and the network's weights are kept:

- the robot model (the whole arm's inverse dynamics, each joint's tracking of its reference, the
  map from its command to what its effort sensor reads) and so the residual channels;
- the normalisation of the robot-dependent channels (``preprocess.ROBOT_SCALED``); the
  position channels keep the training statistics (re-standardising them on a few minutes of
  one robot's trajectories would move a sensor stuck at 0.3 rad onto one reading 0);
- the health check: the robot's normal windows in the network's last feature view, and the
  threshold for the false-alarm rate asked.

The t-SNE reference maps are of the training windows in the network's feature space and stay
as they are; the robot's windows are placed into them through its calibrated input.

The range each joint moved over (:func:`envelope.motion_envelope`) is recorded: a log that moves
beyond it is diagnosed by a health check that never saw such motion (see :mod:`envelope`).

Each log is split in time: its first 70 % fits, its last 30 % is held out for the thresholds;
with several logs the features' threshold is set on each log scored against the others.
With several logs, each is checked against the health check fitted on the others (its physics
under the other logs' robot model): a log that looks faulty to them is refused. One arm (one
JointState topic) is calibrated at a time.
"""

from __future__ import annotations

import dataclasses
import time
import warnings

import numpy as np

from replay import NO_TRUTH, NORMAL_CLASS, ConfigError, LogWarning, Resampled, dead_signals, truth_label

from .dataset import LogSet
from .diagnoser import Diagnoser
from .embeddings import network_features
from .envelope import motion_envelope
from .health import HealthModel, health_view, out_of_group_scores
from .kinds import DEFAULT_FALSE_ALARMS_PER_HOUR
from .preprocess import Normalizer, Preprocessor, RobotModel

FIT_SHARE = 0.7  # of each log, in time; the rest is held out
MIN_HELD_OUT_WINDOWS = 100  # the threshold's tail is fitted on the top 10 % of these: >= 10 points
# A log is refused where the health check of the other logs flags more than this share of one joint's windows:
# per joint, as a fault sits on one (over all the joints, a fault on one of six counts a sixth). Each log judged
# under the other logs' robot model, the normal calibration logs of development arms (seeds 80,000-80,002,
# inside and outside the ranges, 10 of 40 s each, the transfer bench's models) reached at most 0.01 on 1 joint,
# 0.17 on 3, 0.05 on 6; default 2-joint arms at 200 Hz, 2 to 4 logs: 0.10, 0.09, 0.30 (the features); the
# faulty teleop logs (2/3 of one log a reading fault) 0.73. With the features' threshold set as the
# calibration's (and the simulator's healthy-twin noise; arms of seeds 81,001-81,006, 2 inside and 2 outside
# each): 0.0 on 1 joint, at most 0.008 on 3 and on 6; one outside 1-joint arm refused (1.0: its fastest log
# moved twice as fast as the others, and the simulator's noise, a share of each run's own signal, with it).
FAULTY_SHARE = 0.5
# Above this share a log is taken but warned of: one with a fault in half its length came to 0.49 and was taken,
# and the model it made read that fault, and three others, as normal (review, a 7-joint teleop log); normal logs
# in the tests reach 0.40 (the quick transfer bench's outside 1-joint arm, 5 logs of 12 s: per-run SNR), 0.24 and
# 0.18 (3 logs), the development arms' 10 logs of 40 s 0.008.
SUSPECT_SHARE = 0.2


def _time_slice(res: Resampled, a: float, b: float) -> Resampled:
    m = len(res.time_ns)
    sl = slice(int(a * m), int(b * m))
    return Resampled(res.time_ns[sl], res.rate_hz, res.names, {k: v[sl] for k, v in res.signals.items()},
                     res.valid[sl], res.labels[sl], [], res.source_rate_hz)


def _part(data: LogSet, a: float, b: float) -> LogSet:
    return dataclasses.replace(data, logs=[_time_slice(r, a, b) for r in data.logs])


def _check_logs(diag: Diagnoser, data: LogSet) -> None:
    topics = sorted(set(data.topics))
    if len(topics) > 1:
        raise ConfigError(f"the calibration logs hold {len(topics)} arms ({', '.join(topics)}); calibrate one arm "
                          "at a time: choose it with --joint-topic")
    first = data.logs[0]
    for f, res, arm in zip(data.files, data.logs, data.arm):  # arm: a simulated arm's id, else the log's topic
        if list(res.names) != list(first.names):
            raise ConfigError(f"its joints are {','.join(res.names)}, the first log's {','.join(first.names)}: "
                              "calibrate one robot at a time", f)
        if arm != data.arm[0]:
            raise ConfigError(f"its robot is {arm}, the first log's {data.arm[0]}: calibrate one robot at a time", f)
    for f, res, rate in zip(data.files, data.logs, data.source_rate_hz):
        if rate < 0.5 * diag.rate_hz:
            raise ConfigError(f"the log runs at {rate:.1f} Hz, the model at {diag.rate_hz:g} Hz: too coarse to "
                              "resample (it would invent signal); train a model at the log's rate", f)
        dead = dead_signals(res.signals, res.names, diag.channels)
        if dead:
            raise ConfigError(f"its {dead[0]} is NaN throughout: nothing to calibrate on; leave the log out, or the "
                              "joint (--joint-names)", f)
        faulty = res.labels[(res.labels != NO_TRUTH) & (res.labels != NORMAL_CLASS)]  # a fault outside the ten too
        if len(faulty):
            states, counts = np.unique(faulty, return_counts=True)
            raise ConfigError(f"its ground truth shows {truth_label(int(states[counts.argmax()]))}; "
                              "calibrate on logs of normal operation only", f)


def calibrate(diag: Diagnoser, data: LogSet, false_alarms_per_hour: float = DEFAULT_FALSE_ALARMS_PER_HOUR,
              ) -> tuple[Diagnoser, dict]:
    """The model fitted to the robot of ``data`` (its normal logs, read by :func:`load_calibration`), and a report."""
    if not false_alarms_per_hour > 0:
        raise ConfigError(f"--false-alarms-per-hour must be > 0, got {false_alarms_per_hour}")
    _check_logs(diag, data)
    if not Preprocessor.uses_robot_model(diag.channels):
        raise ConfigError(f"a {diag.input_name}-input model has no normal part to calibrate; train a multi-input one")
    fit, held = _part(data, 0.0, FIT_SHARE), _part(data, FIT_SHARE, 1.0)
    robot_model = RobotModel.fit(fit.logs, diag.channels)
    w_fit = fit.windows(lambda r: robot_model, labelled_only=False)
    w_held = held.windows(lambda r: robot_model, labelled_only=False)
    joints = len(data.logs[0].names)
    need = MIN_HELD_OUT_WINDOWS * joints
    if len(w_held.x) < need:
        seconds = (MIN_HELD_OUT_WINDOWS / (1 - FIT_SHARE) * data.stride + diag.window) / diag.rate_hz
        raise ConfigError(f"{data.files[0] if len(data) == 1 else f'{len(data)} logs'}: too little normal operation "
                          f"to calibrate on: {len(w_held.x) // joints} held-out windows a joint, at least "
                          f"{MIN_HELD_OUT_WINDOWS} are needed (about {seconds / 60:.1f} min of usable normal "
                          "operation), because the false-alarm threshold is fitted on them")
    channels = diag.preprocess.input_channels
    robot = Normalizer.fit(w_fit.x[:, :len(channels)])
    pre = Preprocessor(diag.channels, robot_model, diag.preprocess.normalizer.with_robot(robot, channels))
    x_fit_in, x_held_in = pre(w_fit.x), pre(w_held.x)
    det_held = pre.detectors(w_held.x, w_held.source_steps)
    misfit_held = pre.actuator_misfit(w_held.x, NORMAL_CLASS)  # (the same in every health check below: no model)
    det_out, det_run = det_held, w_held.run  # the detectors' thresholds are set on these (and their logs)
    # Each log's robot model fitted on the *other* logs (the actuator map is no model of the motion: the robot's one)
    others = [RobotModel.fit([g for i, g in enumerate(fit.logs) if i != r], diag.channels, like=robot_model)
              for r in range(len(data))] if len(data) > 1 else []
    if "sensor" in det_held and others:
        # Each whole log under the torque model of the other logs: a model fitted on the same log's first 70 %
        # explains its rest better than a new log (with the in-log threshold, 2 of 50 normal 120-s runs of a
        # held-out 3-joint arm had a fault verdict; with each log's last 30 % under the others' model, 1).
        w_out = data.windows(lambda r: others[r], labelled_only=False)
        # (the actuator's detector needs no model: more windows)
        det_out, det_run = pre.detectors(w_out.x, w_out.source_steps), w_out.run
    _, feats_fit = network_features(diag.classifier, x_fit_in)
    proba_held, feats_held = network_features(diag.classifier, x_held_in)
    f_fit, f_held = health_view(feats_fit), health_view(feats_held)

    def health_of(fit_rows, held_rows, x_held, det_held_out, feature_scores=None):
        """The health check fitted on the features of some windows, with the physics detectors' thresholds set on
        held-out normal network inputs ``x_held`` and detectors ``det_held_out``."""
        return HealthModel.fit(f_fit[fit_rows], f_held[held_rows], diag.rate_hz, diag.replay_stride,
                               false_alarms_per_hour, x_held, pre.residual_indices, feature_scores, det_held_out,
                               misfit_held)

    if len(data) > 1:
        log_check = _refuse_faulty_logs(data, (fit, held), others, pre, (w_fit, w_held), (f_fit, f_held),
                                        (det_out, det_run), health_of)
        # The features' threshold from each log scored by the other logs' Gaussian: another day's
        # trajectories move the features more than the rest of the same log does.
        health = health_of(slice(None), slice(None), x_held_in, det_out, out_of_group_scores(
            np.concatenate([f_fit, f_held]), np.concatenate([w_fit.run, w_held.run])))
    else:
        health, log_check = health_of(slice(None), slice(None), x_held_in, det_out), None
    report = {"files": [str(f) for f in data.files], "hashes": list(data.hashes), "joints": list(data.logs[0].names),
              "topic": data.topics[0],  # the arm's JointState topic: another arm's logs are warned of
              "arm": data.arm[0],  # the robot (the logs' arm_id, else the arm's name): another's logs are warned of
              "time_source": data.time_source,  # logs read by the other times are warned of: another clock's timing
              "seconds": float(sum(len(r.time_ns) for r in data.logs) / diag.rate_hz),
              # what the windows clear of gaps and missing values cover (exact where a log has neither)
              "source_rates_hz": [float(r) for r in data.source_rate_hz],  # each log's own, before resampling
              "usable_seconds": float(((len(w_fit.x) + len(w_held.x)) / joints * data.stride
                                       + (len(fit) + len(held)) * (data.length - data.stride)) / diag.rate_hz),
              "envelope": motion_envelope(data.logs, diag.channels),
              "windows": {"fit": int(len(w_fit.x)), "held_out": int(len(w_held.x))},
              # the actuator map's effort per unit of command, per joint (None: the command taken as logged)
              "actuator_gain": robot_model.actuator and robot_model.actuator.gain.tolist(),
              "feature_threshold": health.feature_threshold, "residual_thresholds": list(health.residual_thresholds),
              "signature_threshold": health.signature_threshold,
              "signature_long_threshold": health.signature_long_threshold,
              "actuator_threshold": health.actuator_threshold,
              "actuator_long_threshold": health.actuator_long_threshold,
              "actuator_misfit_threshold": health.actuator_misfit_threshold,  # no detector: unknown above it
              "noise_threshold": health.noise_threshold,
              "false_alarms_per_hour": false_alarms_per_hour,
              "held_out_normal_verdicts": float((health.score(f_held, x_held_in, det_held) <= health.threshold).mean()),
              "held_out_network_normal": float((proba_held.argmax(1) == NORMAL_CLASS).mean()),
              "least_normal_log": log_check,  # None: one log, which no other could judge
              "base_model": diag.identity, "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    calibrated = dataclasses.replace(diag, preprocess=pre, health=health, calibration=report,
                                     created=report["created"])
    return calibrated, report


def load_calibration(diag: Diagnoser, logs, progress: bool = True, **read_options) -> LogSet:
    """The robot's normal logs at the model's rate, windowed as logs are diagnosed (the replay stride)."""
    return diag.read_logs(logs, labelled=False, progress=progress, **read_options)


def _rows(detectors: dict[str, np.ndarray], rows) -> dict[str, np.ndarray]:
    return {k: v[rows] for k, v in detectors.items()}


def _refuse_faulty_logs(data: LogSet, parts: tuple[LogSet, LogSet], others: list[RobotModel], pre: Preprocessor,
                        windows, features, detectors, health_of) -> dict:
    """A log that the health check fitted on the *other* logs flags for much of one joint's windows shows a fault
    (or another robot): refuse it; else return the least normal log, its joint and share of flagged windows.
    (The network's own classes are no test: on a robot unlike its training arms they are not to be trusted
    before calibration.)

    The log's physics are read under the robot model of the other logs: the robot model of all the logs absorbs
    much of a faulty log's fault (a wrist reading 0 for 2/3 of one of three teleop logs passed, its tracking
    residual's threshold 20 times that of the other two logs alone). The residual channels' thresholds are set on
    the other logs' held-out parts under that model; the detectors' (signature, actuator) on the calibration's
    ``detectors`` of the other logs (the windows and their logs: each under its own other-logs model, as a new log
    reads; on held-out parts of logs the model was fitted on, 40-86 % of a normal 2-joint log's windows were
    flagged). With two logs, the other log's detectors were read under a model fitted on this log alone: a fault
    in it can raise their thresholds; three logs or more dilute it. The features keep the one pass of the
    network over the robot model of all the logs (a pass a log would cost as much again each); their threshold
    is set as a calibration on the other logs would set it: each of them scored by the Gaussian of the others
    but this log (with two logs, none is left: the other log's held-out part under its fitted part, as one
    log calibrates)."""
    (fit, held), (w_fit, w_held), (f_fit, f_held), (det_out, det_run) = parts, windows, features, detectors
    f_all, log_of = np.concatenate([f_fit, f_held]), np.concatenate([w_fit.run, w_held.run])
    shares = []  # per log, the share of each joint's windows flagged
    for r in range(len(data)):
        wf = fit.windows(lambda _: others[r], runs=[r], labelled_only=False)
        wh = held.windows(lambda _: others[r], labelled_only=False)
        mine_fit, mine_held, rest = w_fit.run == r, w_held.run == r, wh.run != r
        # the same windows as the pass over the robot model of all the logs: only their residual channels differ
        assert all(np.array_equal(getattr(wf, k), getattr(w_fit, k)[mine_fit]) and
                   np.array_equal(getattr(wh, k), getattr(w_held, k)) for k in ("run", "joint", "end_s"))
        x_held, det_held = pre(wh.x), pre.detectors(wh.x, wh.source_steps)
        rest_of = log_of != r
        scores = out_of_group_scores(f_all[rest_of], log_of[rest_of]) if len(data) > 2 else None
        health = health_of(~mine_fit, ~mine_held, x_held[rest], _rows(det_out, det_run != r), scores)
        mine = np.concatenate([health.score(f_fit[mine_fit], pre(wf.x), pre.detectors(wf.x, wf.source_steps)),
                               health.score(f_held[mine_held], x_held[~rest], _rows(det_held, ~rest))])
        flagged = mine > health.threshold
        joint_of = np.concatenate([wf.joint, wh.joint[~rest]])
        J = len(data.logs[r].names)
        shares.append(np.bincount(joint_of[flagged], minlength=J) / np.maximum(np.bincount(joint_of, minlength=J), 1))
    worst = int(np.argmax([s.max() for s in shares]))  # the log to leave out first
    share, joint = float(shares[worst].max()), data.logs[worst].names[int(shares[worst].argmax())]
    unlike = f"{100 * share:.0f} % of its windows of {joint} are unlike the other logs' normal operation"
    if share > FAULTY_SHARE:
        raise ConfigError(f"{unlike}; calibrate on logs of normal operation only", data.files[worst])
    if share > SUSPECT_SHARE:
        warnings.warn(LogWarning(f"{data.files[worst]}: {unlike}: if it holds a fault, the calibrated model reads "
                                 "that fault as normal; leave it out, or add normal logs (more logs make the "
                                 "judgement of each surer)"), stacklevel=2)
    return {"file": str(data.files[worst]), "joint": joint, "share": share, "limit": FAULTY_SHARE}
