"""One log of a batch: :func:`analyse_log` (read -> windows -> diagnose -> rows), a plain function with
no scheduling framework in it, and :func:`process_chunk`, which runs it on a chunk of logs, skips the
logs already done and leaves the chunk's part."""

from __future__ import annotations

import time
import traceback
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from replay import (FAULT_IDS, FAULTS, NO_VERDICT, NORMAL, JointDiagError, LogWarning, read_arm_logs, truth_id,
                    verdict_id)

from .parts import PROB_COLUMNS, RUN_SCHEMA, WINDOW_SCHEMA, content_key, write_part

if TYPE_CHECKING:  # torch is imported by the worker's set-up, not by importing the batch
    from ..diagnoser import Diagnoser


def analyse_log(path: str | Path, diag: Diagnoser, content_hash: str, rrd_dir: str | Path | None = None,
                read_options: dict | None = None) -> tuple[list[dict], dict]:
    """One log -> (a run row per arm, the window columns: lists, float64 arrays for most numbers). Each arm is
    diagnosed on its own; a log that cannot be read gives one ``error`` row, an arm that cannot be diagnosed an
    ``error`` row of its own; a log read with a warning (cut off, read to its last complete chunk; another arm
    than the model's calibration's) gives ``ok`` rows whose ``message`` says so. Never raises."""
    path = Path(path)
    t0 = time.perf_counter()
    base = {k: None for k in RUN_SCHEMA}
    base.update(run_id=path.stem, file=str(path), content_hash=content_hash, model_id=diag.identity, windows=0)
    windows = {k: [] for k in WINDOW_SCHEMA}
    runs: list[dict] = []
    try:
        with warnings.catch_warnings(record=True) as caught:  # a worker's warning would reach no one: kept in the row
            warnings.simplefilter("always")
            if rrd_dir is not None:
                from ..recording import replay_to_rerun  # rerun is imported only where recordings are made

                results, _, _ = replay_to_rerun(path, diag, save=Path(rrd_dir) / f"{path.stem}.rrd",
                                                read_options=read_options)
            else:
                from ..diagnosis import diagnose_log

                results = []
                for log in read_arm_logs(path, **(read_options or {})):
                    try:
                        results.append(diagnose_log(path, diag, log=log))
                    except JointDiagError as err:
                        runs.append({**base, "run_id": log.run_id, "topic": log.topic, "status": "error",
                                     "message": str(err)})
        said = [w.message for w in caught if issubclass(w.category, LogWarning)]
        for result in results:
            row = dict(base)
            _fill(row, windows, result)
            # The log's warnings (cut off) on each of its arms' rows, an arm's own (another arm's) on its row.
            mine = [str(m) for m in said if getattr(m, "topic", None) in (None, result.topic)]
            row.update(status="ok", message="; ".join(dict.fromkeys(mine)) or None)
            runs.append(row)
    except JointDiagError as err:
        runs = [{**base, "status": "error", "message": str(err)}]
    except Exception as err:  # noqa: BLE001 - one broken log must not end the batch
        where = traceback.extract_tb(err.__traceback__)[-1]
        runs = [{**base, "status": "error",
                 "message": f"{path}: {type(err).__name__}: {err} ({Path(where.filename).name}:{where.lineno})"}]
    order = {t: k for k, t in enumerate(dict.fromkeys(r.get("topic") for r in runs))}
    runs.sort(key=lambda r: order[r.get("topic")])  # stable: arms in the log's order
    for r in runs:
        r["processing_s"] = time.perf_counter() - t0
    return runs, windows


def _fill(run: dict, windows: dict, result) -> None:
    summary = result.summary()
    per_joint = summary["per_joint"]
    run.update(run_id=result.run_id, topic=result.topic, duration_s=result.duration_s, joints=result.joints,
               windows=summary["windows"],
               verdicts=[r["verdict"] for r in per_joint], first_fault_s=[r["first_fault_s"] for r in per_joint],
               window_accuracy=summary["accuracy"])
    beyond = [r["beyond_calibration_s"] for r in per_joint if r["beyond_calibration_s"] is not None]
    run["beyond_calibration_s"] = max(beyond) if beyond else None  # the joint longest beyond its calibrated motion
    faulty = [r for r in per_joint if r["verdict"] not in (NORMAL.id, None)]
    if faulty:  # the run's verdict is that of its most faulty joint: localisation
        worst = max(faulty, key=lambda r: r["fault_windows"])
        run["verdict"], run["fault_joint"] = worst["verdict"], worst["joint"]
    else:  # normal, or none where no joint had a window with all its samples
        run["verdict"] = NORMAL.id if any(r["verdict"] for r in per_joint) else None
        run["fault_joint"] = None
    alarmed = [r for r in per_joint if r["first_fault_s"] is not None]
    # one window may flag several joints (a fault's pull on the arm): the tie goes to the run's faulty joint
    first = min(alarmed, key=lambda r: (r["first_fault_s"], r["joint"] != run["fault_joint"]), default=None)
    run["first_alarm_s"], run["first_alarm_joint"] = (first["first_fault_s"], first["joint"]) if first else (None, None)
    true_faulty = [r for r in per_joint if r["truth"] not in (None, NORMAL.id)]
    if true_faulty:
        t = true_faulty[0]
        run.update(truth=t["truth"], truth_joint=t["joint"], onset_s=t["onset_s"], detection_delay_s=t["detection_delay_s"])
    elif all(r["truth"] == NORMAL.id for r in per_joint):
        run["truth"] = NORMAL.id
    w, j = result.proba.shape[:2]
    cls = result.network_class.reshape(-1)
    p = result.proba.reshape(w * j, -1)
    truth = result.truth.reshape(-1)
    columns = {"run_id": [result.run_id] * (w * j), "file": [str(result.path)] * (w * j),
               "topic": [result.topic] * (w * j), "joint": result.joints * w,
               "start_s": np.repeat(result.start_s, j).astype(np.float64),  # arrays: 8 bytes a number, not 32
               "end_s": np.repeat(result.end_s, j).astype(np.float64),
               "verdict": [verdict_id(v) for v in result.verdict.reshape(-1)],
               "health": [None if not np.isfinite(h) else float(h) for h in result.health.reshape(-1)],
               "health_threshold": [result.threshold] * (w * j),
               "class_id": [None if c == NO_VERDICT else FAULT_IDS[c] for c in cls],
               "class_name": [None if c == NO_VERDICT else FAULTS[c].name for c in cls],
               "confidence": p.max(1).astype(np.float64),
               **{c: p[:, k].astype(np.float64) for k, c in enumerate(PROB_COLUMNS)},
               "truth_id": [truth_id(t) for t in truth]}
    for name, values in columns.items():  # appended: a log with several arms fills them arm after arm
        windows[name] = np.concatenate([windows[name], values]) if isinstance(values, np.ndarray) else \
            windows[name] + values


def process_chunk(paths: list[str], diag: Diagnoser, parts: Path, rrd_dir: str | None, done: dict[str, str],
                  read_options: dict | None = None) -> list[dict]:
    """Hash each log, skip it when ``done`` (key -> part) has it (and its recording exists), analyse
    the others and write their rows as one part. One result per log: key, status, windows, part."""
    results, keys, runs, windows = [], [], [], []
    for path in paths:
        h, key = content_key(path, diag.identity, read_options, diag.classifier.precision)
        if (key in done and not (rrd_dir and not _rrd_exists(rrd_dir, path))) or key in keys:
            results.append({"key": key, "status": "skipped", "windows": 0, "part": done.get(key)})
            continue
        rows, win = analyse_log(path, diag, h, rrd_dir, read_options)
        keys.append(key)
        runs.append(rows)
        windows.append(win)
        ok = all(r["status"] == "ok" for r in rows)
        results.append({"key": key, "status": "ok" if ok else "error", "windows": sum(r["windows"] or 0 for r in rows),
                        "part": None})
    if keys:
        name = write_part(parts, keys, runs, windows)
        for r in results:
            r["part"] = r["part"] or name
    return results


def _rrd_exists(rrd_dir: str, path: str) -> bool:
    return (Path(rrd_dir) / f"{Path(path).stem}.rrd").exists()
