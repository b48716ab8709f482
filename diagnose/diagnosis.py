"""One log through a diagnoser: per-window verdicts, a run summary, and optionally a recording.

``diagnose_log`` is a plain function of (log, model) -> results; ``jointdiag replay`` and
``jointdiag batch`` both call it, the latter once per log in its workers.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from replay import (FAULT_IDS, N_CLASSES, NO_TRUTH, NO_VERDICT, NO_VERDICT_LABEL, NORMAL_CLASS, OTHER_FAULT,
                    OTHER_FAULT_ID, OTHER_FAULT_LABEL, UNKNOWN_CLASS, VERDICT_IDS, VERDICT_LABELS, JointLog, LogError,
                    LogWarning, arm_name, dead_signals, is_gripper, read_joint_log, require_signals, resample,
                    stream_windows, truth_id, verdict_id)

from .dataset import ARM_KEY, LogSet
from .envelope import beyond_envelope
from .diagnoser import Diagnoser, ModelError
from .embeddings import place

SMOOTH = 3  # windows in the causal majority vote behind run verdicts
# Window lengths after a fault's onset within which another joint's faults may be its echo (onset_echoes): the
# windows holding the onset's kick, and the loop's settling and the vote's lag after them (on the development
# arms the healthy joints' echoes ended 0.3-1.2 window lengths after the faulty joint's first fault window).
ECHO_WINDOWS = 1.5
# Windows a forward pass when replaying as fast as possible: a 40-s log in one or two passes; on one
# thread 256 took a batch of 40-s logs 11 % less time than 64.
BATCH = 256


class OtherArmWarning(LogWarning):
    """A calibrated model reads a log of an arm (a JointState topic) other than the one it was calibrated on."""

    def __init__(self, message: str, topic: str | None = None):
        super().__init__(message)
        self.topic = topic  # the arm warned of, where it is one (batch puts the warning on that arm's row)


@dataclass
class RunDiagnosis:
    path: Path
    run_id: str
    joints: list[str]
    rate_hz: float
    duration_s: float
    start_s: np.ndarray  # [W]
    end_s: np.ndarray  # [W]
    proba: np.ndarray  # [W, J, 10]: the network's class probabilities (NaN: no verdict)
    health: np.ndarray  # [W, J]: distance from the robot's normal behaviour (NaN: no health check, or no verdict)
    verdict: np.ndarray  # [W, J]: normal where the health is within the threshold, else the fault or unknown;
    # NO_VERDICT where the window touches a gap in the joint's samples
    threshold: float | None  # the health score above which a window is a fault
    truth: np.ndarray  # [W, J], -1 unknown
    straddle: np.ndarray  # [W, J]
    latency_s: np.ndarray  # [W]: from a window's last sample being due to its verdict being out
    onset_s: dict = field(default_factory=dict)  # joint -> time the true fault starts
    resampled_from_hz: float | None = None
    topic: str = ""  # the arm's JointState topic: rows are keyed by (topic, joint)
    # [J] seconds of the log each joint moves beyond its calibration's range (envelope.beyond_envelope); None:
    # a model without a calibration's envelope
    beyond_calibration_s: np.ndarray | None = None
    beyond_of: str | None = None  # the envelope's signal: "reference" (the features judge nothing beyond) or "position"

    @property
    def predicted(self) -> np.ndarray:
        """The verdict of every window [W, J] (class index, ``UNKNOWN_CLASS`` for an unknown fault)."""
        return self.verdict

    @property
    def network_class(self) -> np.ndarray:
        """The network's own top class [W, J], before the health check (NO_VERDICT where there is none)."""
        return np.where(self.verdict == NO_VERDICT, NO_VERDICT, np.nan_to_num(self.proba, nan=0.0).argmax(-1))

    def smoothed(self) -> np.ndarray:
        """Causal majority over each joint's last ``SMOOTH`` verdicts (ties: the newest window wins, else the
        lowest class). A window without a verdict is skipped, and has none."""
        out = np.full_like(self.verdict, NO_VERDICT)
        for j in range(self.verdict.shape[1]):
            voted = self.verdict[:, j] != NO_VERDICT
            out[voted, j] = _majority(self.verdict[voted, j])
        return out

    def only(self, joint: str) -> RunDiagnosis:
        """The diagnosis of one of its joints (judged with the others: a robot model of the whole arm)."""
        j = [self.joints.index(joint)]
        return replace(self, joints=[joint], proba=self.proba[:, j], health=self.health[:, j],
                       verdict=self.verdict[:, j], truth=self.truth[:, j], straddle=self.straddle[:, j],
                       onset_s={k: v for k, v in self.onset_s.items() if k == joint},
                       beyond_calibration_s=None if self.beyond_calibration_s is None else self.beyond_calibration_s[j])

    def joint_summary(self) -> list[dict]:
        sm = self.smoothed()
        echo = onset_echoes(sm, self.end_s, float(np.median(self.end_s - self.start_s)) if len(self.end_s) else 0.0)
        return [self._joint_row(j, name, sm[:, j], echo[:, j]) for j, name in enumerate(self.joints)]

    def _joint_row(self, j: int, name: str, s: np.ndarray, echo: np.ndarray) -> dict:
        """One joint's verdict (a fault must hold ``SMOOTH`` windows that are no other joint's
        :func:`onset_echoes`), first alarm (the first window the health check flags, before smoothing: an alarm
        is a window's), truth and delay."""
        alarms = ~np.isin(self.verdict[:, j], (NORMAL_CLASS, NO_VERDICT))
        voted = s != NO_VERDICT  # the runs of a fault are counted over the windows with a verdict
        s, end_s = s[voted], self.end_s[voted]
        faulty = s != NORMAL_CLASS
        held = faulty & ~echo[voted]
        verdict = NORMAL_CLASS if voted.any() else NO_VERDICT  # none: no window with all its samples
        if _longest_run(held) >= SMOOTH:
            verdict = int(np.bincount(s[held], minlength=N_CLASSES + 1).argmax())
        first = float(self.end_s[np.argmax(alarms)]) if alarms.any() else None
        true_class = _true_class(self.truth[:, j])
        onset = self.onset_s.get(name)
        delay = detection_delay(s, end_s, true_class, onset)
        ok = (self.truth[:, j] >= 0) & ~self.straddle[:, j] & (self.verdict[:, j] != NO_VERDICT)
        return {"joint": name, "verdict": verdict_id(verdict), "verdict_name": _name(verdict),
                "first_fault_s": first, "truth": None if true_class is None else truth_id(true_class),
                "onset_s": onset, "detection_delay_s": None if delay is None else round(delay, 6),  # (no float dust)
                "accuracy": float((self.predicted[ok, j] == self.truth[ok, j]).mean()) if ok.any() else None,
                "windows": len(voted), "fault_windows": int(faulty.sum()),
                "no_verdict_windows": int((self.verdict[:, j] == NO_VERDICT).sum()),
                "beyond_calibration_s": None if self.beyond_calibration_s is None
                else float(self.beyond_calibration_s[j])}

    def summary(self) -> dict:
        ok = (self.truth >= 0) & ~self.straddle & (self.verdict != NO_VERDICT)
        lat = self.latency_s[np.isfinite(self.latency_s)]
        return {"run_id": self.run_id, "file": str(self.path), "topic": self.topic, "joints": self.joints,
                "windows": int(len(self.end_s)),
                "duration_s": self.duration_s, "rate_hz": self.rate_hz, "resampled_from_hz": self.resampled_from_hz,
                "accuracy": float((self.predicted[ok] == self.truth[ok]).mean()) if ok.any() else None,
                "per_joint": self.joint_summary(), "beyond_calibration_of": self.beyond_of,
                "latency_ms": {"median": float(np.median(lat) * 1e3), "p95": float(np.percentile(lat, 95) * 1e3),
                               "max": float(lat.max() * 1e3)} if len(lat) else None}

    def window_rows(self) -> list[dict]:
        rows, cls = [], self.network_class
        for w in range(len(self.end_s)):
            for j, name in enumerate(self.joints):
                c, v = int(cls[w, j]), int(self.verdict[w, j])
                none = v == NO_VERDICT
                rows.append({"topic": self.topic, "joint": name, "start_s": float(self.start_s[w]),
                             "end_s": float(self.end_s[w]), "verdict": verdict_id(v),
                             "class_id": None if none else FAULT_IDS[c], "class_name": None if none else _name(c),
                             "confidence": None if none else float(self.proba[w, j, c]),
                             "health": _float(self.health[w, j]),
                             "truth": truth_id(self.truth[w, j])})
        return rows


def _episodes(faulty: np.ndarray) -> np.ndarray:
    """[E, 2]: the first and last index of each run of True in ``faulty`` [W]."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], faulty.astype(np.int8), [0]])))
    return edges.reshape(-1, 2) - [0, 1]


def _longest_run(faulty: np.ndarray) -> int:
    ep = _episodes(faulty)
    return int((ep[:, 1] - ep[:, 0] + 1).max()) if len(ep) else 0


def onset_echoes(smoothed: np.ndarray, end_s: np.ndarray, window_s: float) -> np.ndarray:
    """[W, J]: the fault windows of a joint that are the echo of another joint's fault onset. A fault that
    starts kicks the arm (the loop reacts to a jumped reading or a lost torque), and every window holding that
    instant, a window length of them, reads the shaken links of the healthy joints as faults too: the network,
    the features and the residuals alike (on four 3-joint development arms 37 of the 144 healthy joints of
    onset runs got a fault verdict so, 12 with this rule, in a transient of 5 to 12 windows). A joint's run of
    fault windows is such an echo where another joint's run of faults started no later, and this one ends
    within ``ECHO_WINDOWS`` window lengths of that start while the other is still faulty in the window after
    it: a single fault is the one that stays. A second joint's fault that outlasts the echo is its own."""
    faulty = ~np.isin(smoothed, (NORMAL_CLASS, NO_VERDICT))
    echo = np.zeros_like(faulty)
    runs = [_episodes(faulty[:, j]) for j in range(faulty.shape[1])]
    for j, mine in enumerate(runs):
        for a0, a1 in mine:
            if a1 + 1 == len(faulty):  # it lasts to the end of the log: nothing outlasts it
                continue
            for k, theirs in enumerate(runs):
                started = theirs[theirs[:, 0] <= a0, 0]  # the other joint's runs that started no later
                if k != j and len(started) and faulty[a1 + 1, k] \
                        and end_s[a1] <= end_s[started[-1]] + ECHO_WINDOWS * window_s:
                    echo[a0:a1 + 1, j] = True
                    break
    return echo


def _majority(c: np.ndarray) -> np.ndarray:
    """Causal majority over the last ``SMOOTH`` of the verdicts ``c`` [W] (see :meth:`RunDiagnosis.smoothed`)."""
    if not len(c):
        return c.copy()
    counts = np.cumsum(np.eye(N_CLASSES + 1, dtype=np.int32)[c], axis=0)  # [W, K] verdicts so far
    counts[SMOOTH:] -= counts[:-SMOOTH].copy()  # ... within the last SMOOTH windows
    newest_ties = np.take_along_axis(counts, c[:, None], -1)[:, 0] == counts.max(-1)
    return np.where(newest_ties, c, counts.argmax(-1))


def verdict_text(joint_row: dict) -> str:
    """A joint summary's verdict as one says it: ``F6 sensor offset``, ``unknown fault``, ``no verdict``."""
    if joint_row["verdict"] in (None, VERDICT_IDS[UNKNOWN_CLASS]):
        return joint_row["verdict_name"]
    return f"{joint_row['verdict']} {joint_row['verdict_name']}"


def _name(verdict: int) -> str:
    """``normal``, ``sensor offset``, ..., ``unknown fault``, ``no verdict``."""
    if verdict == NO_VERDICT:
        return NO_VERDICT_LABEL
    return VERDICT_LABELS[verdict] if verdict == UNKNOWN_CLASS else VERDICT_LABELS[verdict].split(" ", 1)[1]


def _float(v) -> float | None:
    return None if not np.isfinite(v) else float(v)


def _true_class(truth: np.ndarray) -> int | None:
    """A joint's true class over the run: its (most common) fault if it has one (OTHER_FAULT: one outside the
    ten), else normal; None unknown."""
    known = truth[truth != NO_TRUTH]
    if not len(known):
        return None
    faulty = known[known != NORMAL_CLASS]
    states, counts = np.unique(faulty if len(faulty) else known, return_counts=True)
    return int(states[counts.argmax()])


def detection_delay(verdicts: np.ndarray, end_s: np.ndarray, true_class: int | None, onset_s: float | None):
    """Seconds from the fault's onset to the first window (ending at or after it) with the right verdict: for a
    fault outside the ten, which no class names, any fault verdict (known or unknown).

    None when the joint is normal, the onset is unknown, or the fault is never named.
    """
    if true_class is None or true_class == NORMAL_CLASS or onset_s is None:
        return None
    right = ~np.isin(verdicts, (NORMAL_CLASS, NO_VERDICT)) if true_class == OTHER_FAULT else verdicts == true_class
    hit = right & (end_s >= onset_s)
    return float(end_s[np.argmax(hit)] - onset_s) if hit.any() else None


def check_compatible(log: JointLog, diag: Diagnoser) -> None:
    """Refuse what resampling cannot fix, a log without a signal the model reads, and a robot the model
    was not calibrated for."""
    require_signals(log, diag.channels)
    dead = dead_signals({k: getattr(log, k) for k in log.signals}, log.names, diag.channels)
    if dead:
        raise LogError(f"its {dead[0]} is NaN throughout: nothing of that joint to diagnose; leave the joint out "
                       "(--joint-names; a calibrated model: calibrate without it)", log.path)
    _check_log(diag, log.names, log.rate_hz, log.duration_s, log.path)


def check_log_set(data: LogSet, diag: Diagnoser) -> None:
    """:func:`check_compatible` of logs already read and resampled (``evaluate``'s): each at its own rate.
    (A model with no robot model of any robot is :meth:`Diagnoser.windows`' to refuse, in its own words.)"""
    for path, res, rate in zip(data.files, data.logs, data.source_rate_hz):
        _check_log(diag, res.names, rate, (len(res.time_ns) - 1) / diag.rate_hz, path)
        if diag.preprocess.robot is not None:
            diag.prepare(res, path)  # a robot model of as many joints, and the signals it reads
    _warn_if_other_arm(diag, data.topics, data.arm, data.files[0] if len(data) == 1 else None)
    _warn_if_other_times(diag, data.time_source, data.files[0] if len(data) == 1 else None)


def _warn_if_other_times(diag: Diagnoser, time_source: str, path) -> None:
    """Warn where logs are read by other times than the calibration's (log times against header stamps): the
    two clocks' jitter and lag differ, and two normal logs read by header stamps on a model calibrated by log
    times came out unknown faults."""
    calibrated = diag.calibration.get("time_source")
    if calibrated and time_source != calibrated:
        said = {"log": "log times", "header": "header stamps"}
        warnings.warn(LogWarning(f"{f'{path}: ' if path else ''}read by its {said[time_source]}; the model was "
                                 f"calibrated on logs read by their {said[calibrated]}: read it so (--time-source "
                                 f"{calibrated}), or calibrate by {said[time_source]}"), stacklevel=3)


def _warn_if_other_arm(diag: Diagnoser, topics: list[str], arms: list[str], path) -> None:
    """Warn where logs are of another arm than the calibration's: the other arm of a rig names its joints alike,
    and the joint check lets it through; another simulated arm (its ``arm_id``) has the same topic. A warning, not
    a refusal: a remapped topic may be the same robot. ``arms``: each log's arm_id, else its arm's name (a log
    without an arm_id, of a model calibrated on one, is judged by its topic alone: nothing says its arm)."""
    topic, arm = diag.calibration.get("topic"), diag.calibration.get("arm")
    has_id = arm and arm != arm_name(topic or "")
    other = [(t, f"{t} ({a})" if a and a != arm_name(t or "") else t) for t, a in zip(topics, arms)
             if (t and topic and t != topic) or (a and arm and a != arm and (a != arm_name(t or "") or not has_id))]
    if not other:
        return
    which = f"{path}: its arm is {other[0][1]}" if path else \
        f"{len(other)} of {len(topics)} arms read are of the arm(s) {', '.join(sorted({o[1] for o in other}))}"
    calibrated = f"{topic} ({arm})" if arm and arm != arm_name(topic or "") else topic
    warnings.warn(OtherArmWarning(f"{which}; the model was calibrated on {calibrated}, whose normal need not be this "
                                  "arm's: calibrate it on this arm's normal logs (jointdiag calibrate)",
                                  other[0][0] if path else None), stacklevel=3)


def _check_log(diag: Diagnoser, names, rate_hz: float, duration_s: float, path) -> None:
    """The robot the model was calibrated for (its joints, in order), a rate resampling can serve, and a
    window's length at least."""
    joints = diag.calibration.get("joints")
    if joints and list(names) != list(joints):
        # the log has them all, and a gripper or another order besides: read them; else another robot
        extra = set(names) - set(joints)
        fix = f"read those with --joint-names {','.join(joints)}" if set(joints) <= set(names) and \
            all(is_gripper(n) for n in extra) else "calibrate it for this robot (jointdiag calibrate)"
        raise ModelError(f"the model is calibrated for the joints {', '.join(joints)}; this log has "
                         f"{', '.join(names)}: {fix}", path)
    if rate_hz < 0.5 * diag.rate_hz:
        raise LogError(f"the log runs at {rate_hz:.1f} Hz, the model at {diag.rate_hz:g} Hz: too coarse to "
                       "resample (it would invent signal); train a model at the log's rate", path)
    if duration_s * diag.rate_hz + 1 < diag.window:
        raise LogError(f"the log lasts {duration_s:.2f} s, shorter than one window of {diag.window} samples "
                       f"at {diag.rate_hz:g} Hz", path)


def diagnose_log(path, diag: Diagnoser, *, sink=None, speed: float | None = None, start_s: float | None = None,
                 end_s: float | None = None, joints: list[str] | None = None, log: JointLog | None = None,
                 **read_options) -> RunDiagnosis:
    """Replay one log window by window through ``diag``; ``sink`` (a RerunSink factory) records it."""
    log = log or read_joint_log(path, joints=joints, **read_options)
    check_compatible(log, diag)
    _warn_if_other_arm(diag, [log.topic], [log.run.get(ARM_KEY) or log.arm], log.path)
    _warn_if_other_times(diag, log.time_source, log.path)
    res = resample(log, diag.rate_hz)
    resampled_from = None if abs(log.rate_hz - diag.rate_hz) < 1e-3 * diag.rate_hz else log.rate_hz
    rec = sink(log, res) if sink else None  # the signals as logged
    model_res = diag.prepare(res, log.path)
    steps = stream_windows(log, diag.channels, diag.window, diag.replay_stride, resampled=model_res, speed=speed,
                           start_s=start_s, end_s=end_s, extra=diag.extra_channels(model_res))
    starts, ends, probas, scores, verdicts, truths, straddles, lat = [], [], [], [], [], [], [], []
    pending = []
    J = len(log.names)

    def run(batch) -> None:
        x = np.concatenate([s.x for s in batch])  # [K * J, C, L]
        # Only windows with all their samples are judged: across a gap the signal is an interpolation.
        whole = np.concatenate([s.usable for s in batch])
        maps = bool(rec and diag.tsne)  # the maps only matter to a recording
        proba, score = np.full((len(x), N_CLASSES), np.nan, np.float32), np.full(len(x), np.nan)
        verdict, pos = np.full(len(x), NO_VERDICT), {}
        if whole.any():
            groups, joints = np.repeat(np.arange(len(batch)), J), np.tile(np.arange(J), len(batch))
            if not whole.all():  # no copy where nothing is missing
                x, groups, joints = x[whole], groups[whole], joints[whole]
            proba[whole], score[whole], verdict[whole], views = diag.assess(x, with_views=maps, groups=groups,
                                                                            joints=joints, source_steps=res.source_step)
            for view, p in (place(diag.tsne, views) if maps else {}).items():
                pos[view] = np.full((len(whole), 2), np.nan, np.float32)
                pos[view][whole] = p
        proba, score, verdict = proba.reshape(len(batch), J, -1), score.reshape(-1, J), verdict.reshape(-1, J)
        pos = {v: p.reshape(len(batch), J, 2) for v, p in pos.items()}
        for k, s in enumerate(batch):
            if rec:
                rec.add(s.end_s, proba[k], {v: p[k] for v, p in pos.items()}, score[k], verdict[k])
            starts.append(s.start_s)
            ends.append(s.end_s)
            probas.append(proba[k])
            scores.append(score[k])
            verdicts.append(verdict[k])
            truths.append(s.labels)
            straddles.append(s.straddle)
            lat.append(time.perf_counter() - s.arrived if speed else np.nan)

    for step in steps:
        pending.append(step)
        if speed or len(pending) >= BATCH:
            run(pending)
            pending = []
    if pending:
        run(pending)
    if rec:
        rec.finish(end_s)
    if not ends:
        raise LogError("no window falls inside the chosen --start/--end range", log.path)
    onset = log.fault_onsets()
    t = res.time_s  # the samples of the windows replayed (--start / --end bound the windows' ends)
    replayed = (t >= starts[0] - 1e-9) & (t <= ends[-1] + 1e-9)
    return RunDiagnosis(Path(path), log.run_id, list(log.names), diag.rate_hz, log.duration_s,
                        np.array(starts), np.array(ends), np.stack(probas), np.stack(scores), np.stack(verdicts),
                        diag.health.threshold if diag.health else None, np.stack(truths).astype(np.int64),
                        np.stack(straddles), np.array(lat), onset, resampled_from, topic=log.topic,
                        beyond_calibration_s=beyond_envelope(diag.calibration.get("envelope"), res, replayed),
                        beyond_of=diag.calibration.get("envelope", {}).get("position"))


def format_run(summary: dict) -> str:
    """The lines ``jointdiag replay`` prints for one run's summary."""
    acc = "" if summary["accuracy"] is None else f", accuracy {100 * summary['accuracy']:.2f} % against ground truth"
    arm = f" ({summary['topic']})" if summary.get("topic") else ""
    counts = [r["no_verdict_windows"] for r in summary["per_joint"]]
    shared = counts[0] if len(set(counts)) == 1 else 0  # a gap in the log's messages: said once, not per joint
    gaps = f" ({shared} touch a gap in the log: no verdict)" if shared else ""
    rate = "" if not summary.get("resampled_from_hz") else \
        f", resampled from {summary['resampled_from_hz']:.1f} Hz to the model's {summary['rate_hz']:g} Hz"
    lines = [f"replayed {summary['run_id']}{arm}: {summary['windows']} windows{gaps}{rate}{acc}"]
    for r in summary["per_joint"]:
        first = ""
        if r["first_fault_s"] is not None:  # a joint flagged but never held has no fault verdict to date
            held = r["verdict"] not in (FAULT_IDS[NORMAL_CLASS], None)
            first = f", first fault verdict at {r['first_fault_s']:.2f} s" if held else \
                f", a window flagged at {r['first_fault_s']:.2f} s but no fault held"
        truth = ""
        if r["truth"]:
            other = r["truth"] == OTHER_FAULT_ID  # no class names it: a fault verdict is the right one
            truth = f"; truth {OTHER_FAULT_LABEL if other else r['truth']}"
            if r["onset_s"] is not None:
                truth += f" from {r['onset_s']:.2f} s"
            if r["detection_delay_s"] is not None:  # (its first window so)
                truth += f", {'flagged' if other else 'named right'} {r['detection_delay_s']:.2f} s after the onset"
        verdict = verdict_text(r)
        mine = 0 if shared else r["no_verdict_windows"]
        gaps = f" ({mine} windows touch a gap: no verdict)" if mine else ""
        beyond = r.get("beyond_calibration_s") or 0.0
        beyond = f"; beyond its calibration's motion for {beyond:.1f} s" if beyond else ""
        lines.append(f"  {r['joint']}: {verdict}{gaps}{first}{truth}{beyond}")
    if any(r.get("beyond_calibration_s") for r in summary["per_joint"]):
        how = ("only its physics detectors judge there (the network's features would read the new motion)"
               if summary.get("beyond_calibration_of") == "reference" else "its features may flag the motion itself")
        lines.append(f"  the health check never saw motion like that beyond the calibration's: {how}; calibrate on "
                     "logs that cover it")
    if summary["latency_ms"]:
        lat = summary["latency_ms"]
        lines.append(f"  verdict latency after a window's last sample: median {lat['median']:.1f} ms, "
                     f"p95 {lat['p95']:.1f} ms, max {lat['max']:.1f} ms")
    return "\n".join(lines)


def load_model(path) -> Diagnoser:
    """The model at ``path``, to diagnose logs with; it warns where a model of several arms is uncalibrated, and
    where it has no t-SNE maps to place windows on (the transfer bench's models: it trains without them)."""
    diag = Diagnoser.load(path)
    if not diag.tsne:
        warnings.warn(f"{path}: the model has no t-SNE reference maps (the transfer bench trains without them): "
                      "the recording has no t-SNE panel", stacklevel=2)
    diag.warn_if_uncalibrated(path)
    return diag
