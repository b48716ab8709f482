"""Replay a log through a diagnoser into one Rerun recording (``recording_id`` = the run's id).

Entity tree (time line ``time``: seconds since the log's first sample, from its own stamps):

    /joints/<joint>/signals/{reference,position,velocity,effort,command,fused}   Scalars, every sample
    /joints/<joint>/probability        Scalars, one series per class, every window (at its end)
    /joints/<joint>/confidence         Scalars, the top probability
    /joints/<joint>/verdict            StateChange lane of the predicted class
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

from replay import FAULTS
from replay.joint_log import JointLog
from replay.windows import FUSED_A, FUSED_B, Resampled

TIMELINE = "time"
CLASS_LABELS = [f"{f.id} {f.name}" for f in FAULTS]
# Ten distinct colours (Tableau 10), normal last in grey.
CLASS_COLORS = [(31, 119, 180), (255, 127, 14), (214, 39, 40), (148, 103, 189), (140, 86, 75),
                (227, 119, 194), (188, 189, 34), (23, 190, 207), (44, 160, 44), (127, 127, 127)]
SIGNALS = ("reference", "position", "velocity", "effort", "command", "fused")


def _rgba(c) -> int:
    return (c[0] << 24) | (c[1] << 16) | (c[2] << 8) | 0xFF


def _time(seconds) -> list:
    return [rr.TimeColumn(TIMELINE, duration=np.asarray(seconds, np.float64))]


def blueprint(joints: list[str], views: list[str]) -> rrb.Blueprint:
    """Signals and probabilities on top, the state lanes, the grid of maps, the event log."""
    upto_cursor = rrb.VisibleTimeRange(TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                       end=rrb.TimeRangeBoundary.cursor_relative())
    top = []
    for j in joints:
        top.append(rrb.TimeSeriesView(origin=f"/joints/{j}/signals", name=f"{j}: signals"))
        top.append(rrb.TimeSeriesView(origin=f"/joints/{j}", contents=[f"/joints/{j}/probability",
                                                                     f"/joints/{j}/confidence"],
                                      name=f"{j}: class probabilities"))
    lanes = rrb.StateTimelineView(origin="/joints", contents=["/joints/*/verdict", "/joints/*/ground_truth"],
                                  name="verdict and ground truth")
    maps = rrb.Grid(*[rrb.Spatial2DView(origin=f"/tsne/{v}", name=f"t-SNE: {v}", time_ranges=upto_cursor)
                      for v in views], grid_columns=min(5, max(1, len(views))), name="t-SNE maps")
    events = rrb.TextLogView(origin="/events", name="fault events")
    body = rrb.Vertical(rrb.Grid(*top, grid_columns=2), lanes, maps, events, row_shares=[3, 1, 4, 1.2])
    return rrb.Blueprint(body, rrb.TimePanel(timeline=TIMELINE, expanded=True), collapse_panels=True)


@dataclass
class RerunSink:
    """Builds the recording for one run; ``live`` flushes at every window."""

    rec: rr.RecordingStream
    log: JointLog
    res: Resampled
    maps: dict
    live: bool = False
    _sent_raw: int = 0
    _sent_grid: int = 0
    _rows: list = field(default_factory=list)  # buffered windows
    _last: dict = field(default_factory=dict)  # joint -> last verdict

    def start(self, properties: dict[str, dict]) -> None:
        rec = self.rec
        rec.set_log_time_enabled(False)  # no wall-clock timeline: the same replay gives the same file
        rec.log("/tsne", rr.AnnotationContext([rr.AnnotationInfo(id=i, label=label, color=CLASS_COLORS[i])
                                               for i, label in enumerate(CLASS_LABELS)]), static=True)
        for view, m in self.maps.items():
            rec.log(f"/tsne/{view}/reference", rr.Points2D(m["embedding"], class_ids=m["labels"], radii=0.6),
                    static=True)
        state_cfg = rr.StateConfiguration(values=CLASS_LABELS, labels=CLASS_LABELS,
                                          colors=[_rgba(c) for c in CLASS_COLORS])
        for j in self.log.names:
            base = f"/joints/{j}"
            rec.log(f"{base}/probability", rr.SeriesLines(names=CLASS_LABELS, colors=CLASS_COLORS), static=True)
            rec.log(f"{base}/confidence", rr.SeriesLines(names="confidence", colors=[(0, 0, 0)], widths=2.0),
                    static=True)
            for s in SIGNALS:
                rec.log(f"{base}/signals/{s}", rr.SeriesLines(names=s), static=True)
            rec.log(f"{base}/verdict", state_cfg, static=True)
            rec.log(f"{base}/ground_truth", state_cfg, static=True)
        self._ground_truth()
        for name, values in properties.items():
            rec.send_property(name, rr.AnyValues(**{k: str(v) for k, v in values.items()}))

    def _ground_truth(self) -> None:
        t0 = int(self.log.time_ns[0])
        for j in self.log.names:
            ev = [e for e in self.log.ground_truth if e.joint == j and e.fault_id in {f.id for f in FAULTS}]
            if ev:
                t = [max(0.0, (e.time_ns - t0) / 1e9) for e in ev]
                labels = [CLASS_LABELS[[f.id for f in FAULTS].index(e.fault_id)] for e in ev]
                self.rec.send_columns(f"/joints/{j}/ground_truth", indexes=_time(t),
                                      columns=rr.StateChange.columns(state=labels))

    def _signals(self, until_s: float) -> None:
        """Send every sample up to ``until_s`` not sent yet, column-wise."""
        log, res = self.log, self.res
        t_raw = (log.time_ns - log.time_ns[0]) / 1e9
        b = int(np.searchsorted(t_raw, until_s, side="right"))
        raw = {"position": log.position, "velocity": log.velocity, "effort": log.effort,
               "reference": log.reference, "command": log.command}
        if b > self._sent_raw:
            a = self._sent_raw
            for j, name in enumerate(log.names):
                for s, arr in raw.items():
                    if arr is not None and np.isfinite(arr[a:b, j]).any():
                        self.rec.send_columns(f"/joints/{name}/signals/{s}", indexes=_time(t_raw[a:b]),
                                              columns=rr.Scalars.columns(scalars=arr[a:b, j]))
            self._sent_raw = b
        t_grid = res.time_s
        g = int(np.searchsorted(t_grid, until_s, side="right"))
        if g > self._sent_grid and "reference" in res.signals:
            a = self._sent_grid
            fused = FUSED_A * (res.signals["reference"][a:g] - res.signals["position"][a:g]) \
                + FUSED_B * res.signals["effort"][a:g]
            for j, name in enumerate(log.names):
                self.rec.send_columns(f"/joints/{name}/signals/fused", indexes=_time(t_grid[a:g]),
                                      columns=rr.Scalars.columns(scalars=fused[:, j]))
            self._sent_grid = g

    def add(self, end_s: float, proba: np.ndarray, positions: dict[str, np.ndarray]) -> None:
        """One window step: ``proba`` [J, 10], ``positions`` view -> [J, 2]."""
        self._rows.append((end_s, proba, positions))
        if self.live:
            self.flush()

    def flush(self) -> None:
        if not self._rows:
            return
        rows, self._rows = self._rows, []
        t = np.array([r[0] for r in rows])
        proba = np.stack([r[1] for r in rows])  # [K, J, 10]
        self._signals(float(t[-1]))
        cls = proba.argmax(-1)
        for j, name in enumerate(self.log.names):
            base = f"/joints/{name}"
            self.rec.send_columns(f"{base}/probability", indexes=_time(t),
                                  columns=rr.Scalars.columns(scalars=proba[:, j]))
            self.rec.send_columns(f"{base}/confidence", indexes=_time(t),
                                  columns=rr.Scalars.columns(scalars=proba[:, j].max(-1)))
            for view in rows[0][2]:
                pos = np.stack([r[2][view][j] for r in rows])
                self.rec.send_columns(f"/tsne/{view}/{name}", indexes=_time(t),
                                      columns=rr.Points2D.columns(positions=pos, class_ids=cls[:, j],
                                                                  radii=np.full(len(t), 1.6)))
            self._verdicts(name, t, cls[:, j], proba[:, j].max(-1))

    def _verdicts(self, joint: str, t: np.ndarray, cls: np.ndarray, conf: np.ndarray) -> None:
        prev = self._last.get(joint)
        change = np.flatnonzero(np.concatenate([[prev is None or cls[0] != prev], cls[1:] != cls[:-1]]))
        if not len(change):
            return
        self._last[joint] = int(cls[-1])
        states = [CLASS_LABELS[c] for c in cls[change]]
        self.rec.send_columns(f"/joints/{joint}/verdict", indexes=_time(t[change]),
                              columns=rr.StateChange.columns(state=states))
        texts, levels = [], []
        for k in change:
            before = prev if k == change[0] else cls[k - 1]
            was = "start" if before is None else _short(int(before))
            texts.append(f"{t[k]:.2f} s {joint}: {was} → {CLASS_LABELS[cls[k]]}, p = {conf[k]:.2f}")
            levels.append("INFO" if FAULTS[cls[k]].is_normal else "WARN")
        self.rec.send_columns("/events", indexes=_time(t[change]),
                              columns=rr.TextLog.columns(text=texts, level=levels))

    def finish(self, until_s: float | None = None) -> None:
        self.flush()
        self._signals(np.inf if until_s is None else until_s)


def _short(c: int) -> str:
    return "normal" if FAULTS[c].is_normal else CLASS_LABELS[c]


def open_recording(run_id: str) -> rr.RecordingStream:
    return rr.RecordingStream("jointdiag", recording_id=run_id, send_properties=True)
