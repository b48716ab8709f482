"""Replay a log through a diagnoser into one Rerun recording (``recording_id`` = the run's id).

Entity tree (time line ``time``: seconds since the log's first sample, from its own stamps):

    /joints/<joint>/angle/{reference,position}              Scalars (rad), every sample
    /joints/<joint>/velocity/{reference_velocity,velocity}  Scalars (rad/s), every sample
    /joints/<joint>/torque/{command,effort}                 Scalars (N m, or the robot's unit), every sample
    /joints/<joint>/fused                                   Scalars, the paper's Eq. 6 signal, on the grid
    (a log with several arms: /joints/<arm>/<joint>/..., the arm named after its topic, e.g.
    /joints/robot/arm_left_follow/waist/...; likewise /tsne/<view>/<arm>/<joint>)
    /joints/<joint>/probability        Scalars, one series per class, every window (at its end)
    /joints/<joint>/confidence         Scalars, the top probability
    /joints/<joint>/health/{score,threshold}  Scalars: distance from normal behaviour and the fault threshold
    /joints/<joint>/health_state       StateChange lane: normal / fault
    /joints/<joint>/verdict            StateChange lane of the verdict (a class, or unknown fault)
    /joints/<joint>/ground_truth       StateChange lane of the true class (when the log has it)
    /events                            TextLog: a line each time a verdict changes
    /tsne                              AnnotationContext: class id -> name and colour
    /tsne/<view>/reference             Points2D, static: the training reference windows
    /tsne/<view>/<joint>               Points2D, one point per window at its time

Everything time-varying goes out column-wise (``send_columns``): per sample for the
signals, per window for the rest, as a batch at ``--speed max`` or at each window live.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from replay import (CLASS_LABELS, NO_VERDICT, NO_VERDICT_LABEL, NORMAL_CLASS, VERDICT_LABELS, ConfigError, JointLog,
                    LogError, Resampled, atomic_path, fused_signal, prepare_out_file, read_arm_logs, truth_label)

from .diagnoser import Diagnoser
from .diagnosis import check_compatible, diagnose_log, load_model, verdict_text

TIMELINE = "time"
# Ten distinct colours (Tableau 10), normal last in grey; an unknown fault in black.
CLASS_COLORS = [(31, 119, 180), (255, 127, 14), (214, 39, 40), (148, 103, 189), (140, 86, 75),
                (227, 119, 194), (188, 189, 34), (23, 190, 207), (44, 160, 44), (127, 127, 127)]
VERDICT_COLORS = [*CLASS_COLORS, (0, 0, 0)]
# The verdict lane's states: the verdicts, then "no verdict" (a window touching a gap) in light grey.
LANE_LABELS = (*VERDICT_LABELS, NO_VERDICT_LABEL)
LANE_COLORS = [*VERDICT_COLORS, (220, 220, 220)]
assert LANE_LABELS[NO_VERDICT] == NO_VERDICT_LABEL
# Signals of one unit share a plot: the log attribute behind each series, by plot.
SIGNAL_PLOTS = {"angle": ("reference", "position"), "velocity": ("reference_velocity", "velocity"),
                "torque": ("command", "effort")}
HEALTH_STATES = ("normal", "fault", NO_VERDICT_LABEL)
HEALTH_COLORS = [(44, 160, 44), (214, 39, 40), (220, 220, 220)]


def _rgba(c) -> int:
    return (c[0] << 24) | (c[1] << 16) | (c[2] << 8) | 0xFF


def _rgba_array(colors) -> np.ndarray:
    """0xRRGGBBAA values as uint32 (a plain list of three would read as one RGB colour)."""
    return np.array([_rgba(c) for c in colors], dtype=np.uint32)


def _time(seconds) -> list:
    return [rr.TimeColumn(TIMELINE, duration=np.asarray(seconds, np.float64))]


def blueprint(joints: list[str], views: list[str]) -> rrb.Blueprint:
    """A tab per joint (angles, velocities, torques, class probabilities, health), the state lanes of
    every joint, the grid of maps, the event log."""
    upto_cursor = rrb.VisibleTimeRange(TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                       end=rrb.TimeRangeBoundary.cursor_relative())
    tabs = []
    for j in joints:
        plots = [rrb.TimeSeriesView(origin=f"/joints/{j}/{plot}", name=f"{j}: {plot}") for plot in SIGNAL_PLOTS]
        plots.append(rrb.TimeSeriesView(origin=f"/joints/{j}", contents=[f"/joints/{j}/probability",
                                                                       f"/joints/{j}/confidence"],
                                        name=f"{j}: class probabilities"))
        plots.append(rrb.TimeSeriesView(origin=f"/joints/{j}/health", name=f"{j}: health score and threshold"))
        tabs.append(rrb.Grid(*plots, grid_columns=3, name=j))
    lanes = rrb.StateTimelineView(origin="/joints", name="verdict, health and ground truth")
    maps = rrb.Grid(*[rrb.Spatial2DView(origin=f"/tsne/{v}", name=f"t-SNE: {v}", time_ranges=upto_cursor)
                      for v in views], grid_columns=min(5, max(1, len(views))), name="t-SNE maps")
    events = rrb.TextLogView(origin="/events", name="fault events")
    body = rrb.Vertical(rrb.Tabs(*tabs), lanes, maps, events, row_shares=[3, 1.5, 3.5, 1.2])
    return rrb.Blueprint(body, rrb.TimePanel(timeline=TIMELINE, expanded=False), collapse_panels=True)


@dataclass
class RerunSink:
    """Builds the recording for one run; ``live`` flushes at every window."""

    rec: rr.RecordingStream
    log: JointLog
    res: Resampled
    maps: dict
    threshold: float | None = None  # the health threshold (None: the model has no health check)
    live: bool = False
    prefix: str = ""  # "<arm>/" when the recording holds several arms
    _sent_raw: int = 0
    _sent_grid: int = 0
    _rows: list = field(default_factory=list)  # buffered windows
    _last: dict = field(default_factory=dict)  # joint -> last verdict

    @property
    def entities(self) -> list[str]:
        """The joints' names in the entity tree (``<arm>/<joint>`` with several arms)."""
        return [f"{self.prefix}{n}" for n in self.log.names]

    def start(self) -> None:
        rec = self.rec
        verdict_cfg = rr.StateConfiguration(values=list(LANE_LABELS), labels=list(LANE_LABELS),
                                            colors=_rgba_array(LANE_COLORS))
        health_cfg = rr.StateConfiguration(values=list(HEALTH_STATES), labels=list(HEALTH_STATES),
                                           colors=_rgba_array(HEALTH_COLORS))
        for j in self.entities:
            base = f"/joints/{j}"
            rec.log(f"{base}/probability", rr.SeriesLines(names=CLASS_LABELS, colors=CLASS_COLORS), static=True)
            rec.log(f"{base}/confidence", rr.SeriesLines(names="confidence", colors=[(0, 0, 0)], widths=2.0),
                    static=True)
            for plot, signals in SIGNAL_PLOTS.items():
                for sig in signals:
                    rec.log(f"{base}/{plot}/{sig}", rr.SeriesLines(names=sig), static=True)
            rec.log(f"{base}/fused", rr.SeriesLines(names="fused"), static=True)
            rec.log(f"{base}/health/score", rr.SeriesLines(names="health score", colors=[(31, 119, 180)]),
                    static=True)
            rec.log(f"{base}/health/threshold", rr.SeriesLines(names="threshold", colors=[(214, 39, 40)]),
                    static=True)
            rec.log(f"{base}/verdict", verdict_cfg, static=True)
            rec.log(f"{base}/health_state", health_cfg, static=True)
            rec.log(f"{base}/ground_truth", verdict_cfg, static=True)
        self._ground_truth()

    def _ground_truth(self) -> None:
        t0 = int(self.log.time_ns[0])
        truth = self.log.truth_changes()
        for j, entity in [(n, e) for n, e in zip(self.log.names, self.entities) if n in truth]:
            changes = truth[j]
            t = [max(0.0, (t_ns - t0) / 1e9) for t_ns, _ in changes]
            labels = [truth_label(c) for _, c in changes]  # a custom fault: "a fault outside the ten"
            self.rec.send_columns(f"/joints/{entity}/ground_truth", indexes=_time(t),
                                  columns=rr.StateChange.columns(state=labels))

    def _signals(self, until_s: float) -> None:
        """Send every sample up to ``until_s`` not sent yet, column-wise."""
        log, res = self.log, self.res
        t_raw = log.time_s
        b = int(np.searchsorted(t_raw, until_s, side="right"))
        if b > self._sent_raw:
            a = self._sent_raw
            for j, name in enumerate(self.entities):
                for plot, signals in SIGNAL_PLOTS.items():
                    for sig in signals:
                        arr = getattr(log, sig)
                        if arr is not None and np.isfinite(arr[a:b, j]).any():
                            self.rec.send_columns(f"/joints/{name}/{plot}/{sig}", indexes=_time(t_raw[a:b]),
                                                  columns=rr.Scalars.columns(scalars=arr[a:b, j]))
            self._sent_raw = b
        t_grid = res.time_s
        g = int(np.searchsorted(t_grid, until_s, side="right"))
        if g > self._sent_grid and {"reference", "effort"} <= set(res.signals):
            a = self._sent_grid
            fused = fused_signal(res.signals["reference"][a:g], res.signals["position"][a:g],
                                 res.signals["effort"][a:g])
            for j, name in enumerate(self.entities):
                self.rec.send_columns(f"/joints/{name}/fused", indexes=_time(t_grid[a:g]),
                                      columns=rr.Scalars.columns(scalars=fused[:, j]))
            self._sent_grid = g

    def add(self, end_s: float, proba: np.ndarray, positions: dict[str, np.ndarray], health: np.ndarray,
            verdict: np.ndarray) -> None:
        """One window step: ``proba`` [J, 10], ``positions`` view -> [J, 2], ``health`` and ``verdict`` [J]."""
        self._rows.append((end_s, proba, positions, health, verdict))
        if self.live:
            self.flush()

    def flush(self) -> None:
        if not self._rows:
            return
        rows, self._rows = self._rows, []
        t = np.array([r[0] for r in rows])
        proba = np.stack([r[1] for r in rows])  # [K, J, 10]
        health = np.stack([r[3] for r in rows])  # [K, J]
        verdict = np.stack([r[4] for r in rows])  # [K, J]
        self._signals(float(t[-1]))
        for j, name in enumerate(self.entities):
            base = f"/joints/{name}"
            self.rec.send_columns(f"{base}/probability", indexes=_time(t),
                                  columns=rr.Scalars.columns(scalars=proba[:, j]))
            self.rec.send_columns(f"{base}/confidence", indexes=_time(t),
                                  columns=rr.Scalars.columns(scalars=proba[:, j].max(-1)))
            if self.threshold is not None:
                self.rec.send_columns(f"{base}/health/score", indexes=_time(t),
                                      columns=rr.Scalars.columns(scalars=health[:, j]))
                self.rec.send_columns(f"{base}/health/threshold", indexes=_time(t),
                                      columns=rr.Scalars.columns(scalars=np.full(len(t), self.threshold)))
            placed = verdict[:, j] != NO_VERDICT  # a window without a verdict is not placed
            for view in rows[0][2] if placed.any() else ():
                pos = np.stack([r[2][view][j] for r in rows])[placed]
                self.rec.send_columns(f"/tsne/{view}/{name}", indexes=_time(t[placed]),
                                      columns=rr.Points2D.columns(positions=pos, class_ids=verdict[placed, j],
                                                                  radii=np.full(len(pos), 1.6),
                                                                  show_labels=np.zeros(len(pos), bool)))
            self._verdicts(name, t, verdict[:, j], proba[:, j].max(-1))

    def _lane(self, path: str, key: str, t: np.ndarray, states: np.ndarray, labels) -> np.ndarray:
        """Send the changes of a state lane; returns the indices where it changed."""
        prev = self._last.get(key)
        change = np.flatnonzero(np.concatenate([[prev is None or states[0] != prev], states[1:] != states[:-1]]))
        if len(change):
            self._last[key] = int(states[-1])
            self.rec.send_columns(path, indexes=_time(t[change]),
                                  columns=rr.StateChange.columns(state=[labels[c] for c in states[change]]))
        return change

    def _verdicts(self, joint: str, t: np.ndarray, cls: np.ndarray, conf: np.ndarray) -> None:
        prev = self._last.get(joint)
        health = np.where(cls == NO_VERDICT, HEALTH_STATES.index(NO_VERDICT_LABEL), (cls != NORMAL_CLASS).astype(int))
        self._lane(f"/joints/{joint}/health_state", f"{joint}/health", t, health, HEALTH_STATES)
        change = self._lane(f"/joints/{joint}/verdict", joint, t, cls, LANE_LABELS)
        if not len(change):
            return
        texts, levels = [], []
        for k in change:
            before = prev if k == change[0] else cls[k - 1]
            was = "start" if before is None else _short(int(before))
            p = "" if cls[k] == NO_VERDICT else f", p = {conf[k]:.2f}"
            texts.append(f"{t[k]:.2f} s {joint}: {was} → {LANE_LABELS[cls[k]]}{p}")
            levels.append("WARN" if cls[k] not in (NORMAL_CLASS, NO_VERDICT) else "INFO")
        self.rec.send_columns("/events", indexes=_time(t[change]),
                              columns=rr.TextLog.columns(text=texts, level=levels))

    def finish(self, until_s: float | None = None) -> None:
        self.flush()
        self._signals(np.inf if until_s is None else until_s)


def start_recording(rec: rr.RecordingStream, maps: dict, properties: dict[str, dict]) -> None:
    """What a recording holds once, whatever its arms: the class colours, the t-SNE reference maps, properties."""
    rec.set_log_time_enabled(False)  # no wall-clock timeline: the same replay gives the same file
    rec.log("/tsne", rr.AnnotationContext([rr.AnnotationInfo(id=i, label=label, color=VERDICT_COLORS[i])
                                           for i, label in enumerate(VERDICT_LABELS)]), static=True)
    for view, m in maps.items():
        rec.log(f"/tsne/{view}/reference", rr.Points2D(m["embedding"], class_ids=m["labels"], radii=0.6,
                                                       show_labels=False), static=True)
    for name, values in properties.items():
        rec.send_property(name, rr.AnyValues(**{k: str(v) for k, v in values.items()}))


def _short(c: int) -> str:
    return "normal" if c == NORMAL_CLASS else LANE_LABELS[c]


def open_recording(run_id: str) -> rr.RecordingStream:
    return rr.RecordingStream("jointdiag", recording_id=run_id, send_properties=True)


def default_rrd(log_path: Path) -> Path:
    """Beside the log: run.mcap -> run.rrd (a bag folder: folder.rrd beside it)."""
    log_path = Path(log_path)
    return log_path.parent / f"{log_path.name if log_path.is_dir() else log_path.stem}.rrd"


def replay_to_rerun(log_path, model_path, *, save=None, spawn=False, serve=False, port=9876, web_port=9090,
                    speed=None, start_s=None, end_s=None, joint=None, read_options=None):
    """Replay a log into one recording delivered to a file, a spawned viewer and/or a local server.

    ``model`` is a checkpoint path or a loaded :class:`Diagnoser`. Every arm of the log (see
    ``replay.read_arm_logs``) is diagnosed on its own; with several, each arm's joints sit under
    ``/joints/<arm>/``. Returns the :class:`RunDiagnosis` of each arm, the saved path (or None) and
    the server process (or None). Every arm is checked before anything is written.
    """
    if not Path(log_path).exists():  # said before the model's load has its say (an uncalibrated model's warning)
        raise LogError("no such file or folder", Path(log_path))
    diag = model_path if isinstance(model_path, Diagnoser) else load_model(model_path)
    options = dict(read_options or {})
    if joint and options.get("joints") is not None:
        raise ConfigError("give --joint or --joint-names, not both")
    # A robot model of the whole arm judges a joint with the others: they are read, the joint reported.
    whole_arm = bool(joint) and diag.preprocess.robot is not None and diag.preprocess.robot.joints > 1
    if joint and not whole_arm:
        options["joints"] = [joint]
    elif joint:
        calibrated = diag.calibration.get("joints")
        if calibrated and joint not in calibrated:
            raise ConfigError(f"--joint {joint}: the model is calibrated for the joints {', '.join(calibrated)}")
        options["joints"] = calibrated  # uncalibrated (None): the log's every joint, checked against the model
    logs = read_arm_logs(log_path, **options)
    lacking = [log for log in logs if joint not in log.names] if whole_arm else []
    if lacking:
        raise ConfigError(f"--joint {joint}: the joints of {lacking[0].topic} are {', '.join(lacking[0].names)}",
                          Path(log_path))
    if speed is not None and len(logs) > 1:
        raise ConfigError(f"--speed paces one arm; the log maps {len(logs)} ({', '.join(lg.topic for lg in logs)}): "
                          "choose one with --joint-topic")
    for log in logs:
        check_compatible(log, diag)
    several = len(logs) > 1
    prefixes = [f"{log.arm}/" if several else "" for log in logs]
    out = Path(save) if save else (None if spawn or serve else default_rrd(log_path))
    rec = open_recording(logs[0].run_id)
    sinks, proxy = [], None
    if spawn:
        rec.spawn(port=port, connect=False)
        sinks.append(rr.GrpcSink(f"rerun+http://127.0.0.1:{port}/proxy"))
    if serve:
        proxy = _start_proxy(port, web_port)
        sinks.append(rr.GrpcSink(f"rerun+http://127.0.0.1:{port}/proxy"))
    bp = blueprint([f"{p}{n}" for p, log in zip(prefixes, logs) for n in log.names], list(diag.tsne))

    def run(file_path=None):
        rec.set_sinks(*sinks, *([rr.FileSink(str(file_path))] if file_path else []), default_blueprint=bp)
        start_recording(rec, diag.tsne, {
            "run": logs[0].run or {"file": str(log_path), "arms": ", ".join(lg.topic for lg in logs)},
            "model": {"kind": diag.kind, "identity": diag.identity, "window": diag.window, "stride": diag.stride,
                      "rate_hz": diag.rate_hz, "channels": ",".join(diag.channels), "created": diag.created}})
        results = []
        for log, prefix in zip(logs, prefixes):
            def make_sink(lg, res, prefix=prefix):
                sink = RerunSink(rec, lg, res, diag.tsne, diag.health.threshold if diag.health else None,
                                 live=speed is not None, prefix=prefix)
                sink.start()
                return sink

            results.append(diagnose_log(log_path, diag, sink=make_sink, speed=speed, start_s=start_s, end_s=end_s,
                                        log=log))
        if whole_arm:
            results = [r.only(joint) for r in results]
        verdicts = {f"verdict_{p}{r['joint']}": verdict_text(r)
                    for p, result in zip(prefixes, results) for r in result.summary()["per_joint"]}
        windows = sum(len(r.end_s) for r in results)
        accuracies = [r.summary()["accuracy"] for r in results if r.summary()["accuracy"] is not None]
        rec.send_property("result", rr.AnyValues(**{
            "windows": str(windows),
            "accuracy": f"{np.mean(accuracies):.4f}" if accuracies else "n/a (no ground truth)", **verdicts}))
        rec.flush()
        rec.disconnect()
        return results

    if out is not None:
        prepare_out_file(out, "a file name ending in .rrd")  # a file we can write, or one clear line
        with atomic_path(out) as tmp:  # the recording streams to a temporary name, renamed on success
            results = run(tmp)
        if out.stat().st_size == 0:
            raise ConfigError("the recording came out empty", out)
    else:
        results = run()
    return results, out, proxy


def _start_proxy(port: int, web_port: int):
    """The Rerun CLI as a gRPC proxy and web viewer, bound to 127.0.0.1 only."""
    import socket
    import subprocess
    import sys

    exe = Path(sys.executable).parent / "rerun"
    proxy = subprocess.Popen([str(exe) if exe.exists() else "rerun", "--serve-web", "--bind", "127.0.0.1",
                              "--port", str(port), "--web-viewer-port", str(web_port)],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    for _ in range(100):
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return proxy
        if proxy.poll() is not None:
            break
        time.sleep(0.1)
    proxy.kill()
    raise ConfigError(f"could not start the Rerun server on 127.0.0.1:{port} (port in use?)")


