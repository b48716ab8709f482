"""Batch parts and tables: one part per finished log, keyed by its content and the model; the tables
rebuilt from the parts by streaming, and the summary of a batch.

Each finished log leaves ``DIR/parts/<key>.windows.parquet`` then ``<key>.run.parquet`` (written
atomically, the run file last: its presence marks the log done).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import polars as pl

from replay import FAULT_IDS, N_CLASSES, NORMAL, VERDICT_IDS, VERDICT_LABELS, atomic_path, file_hash

PARTS = "parts"
PROB_COLUMNS = [f"p_{f}" for f in FAULT_IDS]
WINDOW_SCHEMA = {"run_id": pl.String, "file": pl.String, "topic": pl.String, "joint": pl.String, "start_s": pl.Float64,
                 "end_s": pl.Float64, "verdict": pl.String, "health": pl.Float64, "health_threshold": pl.Float64,
                 "class_id": pl.String, "class_name": pl.String, "confidence": pl.Float64,
                 **{c: pl.Float64 for c in PROB_COLUMNS}, "truth_id": pl.String}
RUN_SCHEMA = {"run_id": pl.String, "file": pl.String, "topic": pl.String, "content_hash": pl.String, "status": pl.String,
              "message": pl.String, "duration_s": pl.Float64, "joints": pl.List(pl.String), "windows": pl.Int64,
              "verdict": pl.String, "fault_joint": pl.String, "verdicts": pl.List(pl.String),
              "first_fault_s": pl.List(pl.Float64), "first_alarm_s": pl.Float64, "first_alarm_joint": pl.String,
              "truth": pl.String,
              "truth_joint": pl.String, "onset_s": pl.Float64, "detection_delay_s": pl.Float64,
              "window_accuracy": pl.Float64, "model_id": pl.String, "processing_s": pl.Float64}


def part_key(content_hash: str, model_id: str, read_options: dict | None = None) -> str:
    """The part of a log diagnosed by a model; other read options (other topics or joints) are another part."""
    key = f"{content_hash[:20]}-{model_id}"
    if read_options:
        key += "-" + hashlib.sha256(json.dumps(read_options, sort_keys=True, default=str).encode()).hexdigest()[:8]
    return key


def content_key(path: str, model_id: str, read_options: dict | None = None) -> tuple[str, str]:
    """(content sha256, part key) of a log; an unreadable file gets a key from its path."""
    try:
        h = file_hash(Path(path))
    except OSError:  # analyse_log reports why in the log's error row
        h = "unreadable-" + hashlib.sha256(path.encode()).hexdigest()
    return h, part_key(h, model_id, read_options)


def write_part(parts: Path, key: str, runs: list[dict], windows: dict) -> None:
    """A log's window rows, then its run rows (one per arm)."""
    with atomic_path(parts / f"{key}.windows.parquet") as tmp:
        pl.DataFrame(windows, schema=WINDOW_SCHEMA).write_parquet(tmp)
    with atomic_path(parts / f"{key}.run.parquet") as tmp:  # last: its presence marks the log done
        pl.DataFrame(runs, schema=RUN_SCHEMA).write_parquet(tmp)


def consolidate(out: Path, keys: list[str]) -> dict:
    """Rebuild runs.parquet and windows.parquet from the parts of ``keys`` (streaming) and summarise."""
    parts = out / PARTS
    keys = list(dict.fromkeys(keys))  # the same content twice is one run
    run_files = [parts / f"{k}.run.parquet" for k in keys if (parts / f"{k}.run.parquet").exists()]
    win_files = [parts / f"{k}.windows.parquet" for k in keys if (parts / f"{k}.run.parquet").exists()]
    with atomic_path(out / "runs.parquet") as tmp:
        (pl.scan_parquet(run_files) if run_files else pl.LazyFrame(schema=RUN_SCHEMA)).sink_parquet(tmp)
    with atomic_path(out / "windows.parquet") as tmp:
        (pl.scan_parquet(win_files) if win_files else pl.LazyFrame(schema=WINDOW_SCHEMA)).sink_parquet(tmp)
    return summarise(pl.read_parquet(out / "runs.parquet"), out / "windows.parquet")


def summarise(runs: pl.DataFrame, windows_path: Path) -> dict:
    ok = runs.filter(pl.col("status") == "ok")
    verdicts = {r["verdict"]: r["len"] for r in ok.group_by("verdict").len().sort("verdict").iter_rows(named=True)}
    out = {"runs": runs.height, "ok": ok.height, "errors": runs.height - ok.height,
           "verdicts": {VERDICT_LABELS[VERDICT_IDS.index(v)]: n for v, n in
                        sorted(verdicts.items(), key=lambda kv: VERDICT_IDS.index(kv[0]))},
           "error_messages": runs.filter(pl.col("status") != "ok")["message"].to_list()[:20]}
    labelled = ok.filter(pl.col("truth").is_not_null())
    if labelled.height:
        # rows: the ten true classes; columns: the verdicts, unknown fault last
        cm = np.zeros((N_CLASSES, len(VERDICT_IDS)), int)
        for t, v in labelled.select("truth", "verdict").iter_rows():
            cm[FAULT_IDS.index(t), VERDICT_IDS.index(v)] += 1
        win = pl.scan_parquet(windows_path).filter(pl.col("truth_id").is_not_null()).select(
            (pl.col("verdict") == pl.col("truth_id")).mean().alias("acc"), pl.len().alias("n")).collect()
        delays = labelled["detection_delay_s"].drop_nulls()
        faulty = labelled.filter(pl.col("truth") != NORMAL.id)
        out.update(run_accuracy=float(np.trace(cm[:, :N_CLASSES]) / cm.sum()), confusion=cm.tolist(),
                   classes=list(FAULT_IDS), verdict_classes=list(VERDICT_IDS),
                   window_accuracy=float(win["acc"][0]) if win["n"][0] else None,
                   mean_detection_delay_s=float(delays.mean()) if len(delays) else None,
                   detected_runs=len(delays),
                   missed_faults=int(faulty.filter(pl.col("detection_delay_s").is_null()).height),
                   localised_runs=int(faulty.filter(pl.col("fault_joint") == pl.col("truth_joint")).height),
                   faulty_runs=faulty.height,
                   false_alarm_runs=int(labelled.filter((pl.col("truth") == NORMAL.id)
                                                        & (pl.col("verdict") != NORMAL.id)).height))
    return out
