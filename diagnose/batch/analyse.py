"""One log of a batch: :func:`analyse_log` (read -> windows -> diagnose -> rows), a plain function with
no scheduling framework in it, and :func:`process_one`, which skips a log whose part exists."""

from __future__ import annotations

import time
import traceback
import warnings
from pathlib import Path

import numpy as np

from replay import FAULT_IDS, FAULTS, NORMAL, VERDICT_IDS, JointDiagError

from ..diagnoser import Diagnoser
from .parts import PROB_COLUMNS, RUN_SCHEMA, WINDOW_SCHEMA, content_key, write_part

def analyse_log(path: str | Path, diag: Diagnoser, content_hash: str, rrd_dir: str | Path | None = None) -> tuple[dict, dict]:
    """One log -> (its run row, its window columns). Bad logs give an ``error`` row, never raise."""
    path = Path(path)
    t0 = time.perf_counter()
    run = {k: None for k in RUN_SCHEMA}
    run.update(run_id=path.stem, file=str(path), content_hash=content_hash, model_id=diag.identity, windows=0)
    windows = {k: [] for k in WINDOW_SCHEMA}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a cut-off log's note would go nowhere useful from a worker
            if rrd_dir is not None:
                from ..recording import replay_to_rerun  # rerun is imported only where recordings are made

                result, _, _ = replay_to_rerun(path, diag, save=Path(rrd_dir) / f"{path.stem}.rrd")
            else:
                from ..diagnosis import diagnose_log

                result = diagnose_log(path, diag)
        _fill(run, windows, result)
        run["status"] = "ok"
    except JointDiagError as err:
        run.update(status="error", message=str(err))
    except Exception as err:  # noqa: BLE001 - one broken log must not end the batch
        where = traceback.extract_tb(err.__traceback__)[-1]
        run.update(status="error", message=f"{path}: {type(err).__name__}: {err} ({Path(where.filename).name}:{where.lineno})")
    run["processing_s"] = time.perf_counter() - t0
    return run, windows


def _fill(run: dict, windows: dict, result) -> None:
    summary = result.summary()
    per_joint = summary["per_joint"]
    run.update(run_id=result.run_id, duration_s=result.duration_s, joints=result.joints, windows=summary["windows"],
               verdicts=[r["verdict"] for r in per_joint], first_fault_s=[r["first_fault_s"] for r in per_joint],
               window_accuracy=summary["accuracy"])
    faulty = [r for r in per_joint if r["verdict"] != NORMAL.id]
    if faulty:  # the run's verdict is that of its most faulty joint: localisation
        worst = max(faulty, key=lambda r: r["fault_windows"])
        run["verdict"], run["fault_joint"] = worst["verdict"], worst["joint"]
    else:
        run["verdict"], run["fault_joint"] = NORMAL.id, None
    firsts = [(r["first_fault_s"], r["joint"]) for r in per_joint if r["first_fault_s"] is not None]
    run["first_alarm_s"], run["first_alarm_joint"] = min(firsts) if firsts else (None, None)
    true_faulty = [r for r in per_joint if r["truth"] not in (None, NORMAL.id)]
    if true_faulty:
        t = true_faulty[0]
        run.update(truth=t["truth"], truth_joint=t["joint"], onset_s=t["onset_s"], detection_delay_s=t["detection_delay_s"])
    elif all(r["truth"] == NORMAL.id for r in per_joint):
        run["truth"] = NORMAL.id
    w, j = result.proba.shape[:2]
    windows["run_id"] = [result.run_id] * (w * j)
    windows["file"] = [str(result.path)] * (w * j)
    windows["joint"] = result.joints * w
    windows["start_s"] = np.repeat(result.start_s, j).tolist()
    windows["end_s"] = np.repeat(result.end_s, j).tolist()
    windows["verdict"] = [VERDICT_IDS[v] for v in result.verdict.reshape(-1)]
    windows["health"] = [None if not np.isfinite(h) else float(h) for h in result.health.reshape(-1)]
    windows["health_threshold"] = [result.threshold] * (w * j)
    flat = result.network_class.reshape(-1)
    windows["class_id"] = [FAULT_IDS[c] for c in flat]
    windows["class_name"] = [FAULTS[c].name for c in flat]
    p = result.proba.reshape(w * j, -1)
    windows["confidence"] = p.max(1).tolist()
    for k, c in enumerate(PROB_COLUMNS):
        windows[c] = p[:, k].tolist()
    truth = result.truth.reshape(-1)
    windows["truth_id"] = [FAULT_IDS[t] if t >= 0 else None for t in truth]


def process_one(path: str, diag: Diagnoser, parts: Path, rrd_dir: str | None) -> dict:
    """Hash one log, skip it when its part (and recording) exist, else analyse it and write its part."""
    h, key = content_key(path, diag.identity)
    if (parts / f"{key}.run.parquet").exists() and not (rrd_dir and not _rrd_exists(rrd_dir, path)):
        return {"key": key, "status": "skipped", "windows": 0}
    run, windows = analyse_log(path, diag, h, rrd_dir)
    write_part(parts, key, run, windows)
    return {"key": key, "status": run["status"], "windows": run["windows"]}


def _rrd_exists(rrd_dir: str, path: str) -> bool:
    return (Path(rrd_dir) / f"{Path(path).stem}.rrd").exists()
