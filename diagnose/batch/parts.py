"""Batch parts and tables: one part per finished chunk of logs, its rows keyed by each log's content,
the model, the code, the reading options and the precision; the tables written from the parts as they
come in, and the summary of a batch.

A chunk leaves ``DIR/parts/<name>.windows.parquet`` then ``<name>.runs.parquet`` (each written
atomically, the runs file last: its presence marks the chunk's logs done). Both carry a ``key``
column that the final tables drop. The tables are written while the batch runs, a part as it
comes in, so the main process does it between its own chunks instead of after the last one. Few
parts, read one at a time, their rows gathered into row groups of about ROW_GROUP_BYTES (a
Parquet writer keeps the metadata of every row group until it closes), keep the memory of a
batch nearly flat, where one part file per log, scanned all at once, grew by ~30 kB a log.
"""

from __future__ import annotations

import hashlib
import json
import os
import uuid
from functools import cache
from itertools import chain
from pathlib import Path

# Polars' own allocator (jemalloc) hands freed pages back at once, not after Polars' 0.5 s / 1 s
# decay: a batch writes and reads a part per chunk, and those pages, kept, were the largest share of
# its growth in memory with the number of logs (measured in-process, 1,000 -> 10,000 logs: +7.5 ->
# +2.1 MB in its maps). Polars appends this to its own setting when it is first imported (here, for
# the CLI's batch); the helper processes inherit it.
os.environ.setdefault("_RJEM_MALLOC_CONF", "dirty_decay_ms:0,muzzy_decay_ms:0")

import numpy as np  # noqa: E402 - after the allocator setting
import polars as pl  # noqa: E402

from replay import (FAULT_IDS, N_CLASSES, NO_VERDICT_LABEL, NORMAL, OTHER_FAULT_ID, VERDICT_IDS, VERDICT_LABELS,
                    atomic_path, file_hash)

PARTS = "parts"
RUNS_SUFFIX, WINDOWS_SUFFIX = ".runs.parquet", ".windows.parquet"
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
              "window_accuracy": pl.Float64, "beyond_calibration_s": pl.Float64, "model_id": pl.String,
              "processing_s": pl.Float64}


@cache
def code_digest() -> str:
    """A digest of the sources that make a log's rows (the replay and diagnose packages as installed): rows
    written by other code (an upgrade, an edit of the verdict rules) are not reused, they are made again."""
    import diagnose
    import replay

    h = hashlib.sha256(replay.__version__.encode())  # all there is where the sources are not files (a zip)
    for package in (replay, diagnose):
        root = Path(package.__file__).parent
        for f in sorted(root.rglob("*.py")):
            if f.name.startswith(".") or not f.is_file():  # an editor's lock file or a dangling link
                continue
            h.update(f.relative_to(root.parent).as_posix().encode() + b"\0" + f.read_bytes())
    return h.hexdigest()[:8]


def part_key(content_hash: str, model_id: str, read_options: dict | None = None, precision: str = "fp32") -> str:
    """The rows of a log diagnosed by a model with this code (:func:`code_digest`); other read options (other
    topics or joints) and a precision other than fp32 (its numbers differ) are other rows."""
    key = f"{content_hash[:20]}-{model_id}-{code_digest()}"
    if read_options:
        key += "-" + hashlib.sha256(json.dumps(read_options, sort_keys=True, default=str).encode()).hexdigest()[:8]
    return key + ("" if precision == "fp32" else f"-{precision}")


def content_key(path: str, model_id: str, read_options: dict | None = None, precision: str = "fp32") -> tuple[str, str]:
    """(content sha256, part key) of a log; an unreadable file gets a key from its path."""
    try:
        h = file_hash(Path(path))
    except OSError:  # analyse_log reports why in the log's error row
        h = "unreadable-" + hashlib.sha256(path.encode()).hexdigest()
    return h, part_key(h, model_id, read_options, precision)


def write_part(parts: Path, keys: list[str], runs: list[list[dict]], windows: list[dict]) -> str:
    """One chunk's rows (per log: its key, its run rows, one per arm, and its window columns) as a part;
    returns its name."""
    name = uuid.uuid4().hex
    columns = [pl.concat([pl.Series(c, w[c], dtype=dtype) for w in windows]) for c, dtype in WINDOW_SCHEMA.items()]
    columns.append(pl.Series("key", [k for k, w in zip(keys, windows) for _ in range(len(w["run_id"]))], pl.String))
    with atomic_path(parts / f"{name}{WINDOWS_SUFFIX}") as tmp:
        pl.DataFrame(columns).write_parquet(tmp)
    rows = list(chain.from_iterable(runs))
    row_keys = [k for k, r in zip(keys, runs) for _ in r]
    with atomic_path(parts / f"{name}{RUNS_SUFFIX}") as tmp:  # last: its presence marks the logs done
        pl.DataFrame(rows, schema=RUN_SCHEMA).with_columns(key=pl.Series(row_keys, dtype=pl.String)).write_parquet(tmp)
    return name


def done_keys(parts: Path) -> dict[str, str]:
    """key -> name of the part that holds it, for every finished part in ``parts``."""
    done: dict[str, str] = {}
    for f in sorted(parts.glob(f"*{RUNS_SUFFIX}")):
        name = f.name[: -len(RUNS_SUFFIX)]
        for key in pl.read_parquet(f, columns=["key"])["key"]:
            done.setdefault(key, name)
    return done


# Window rows (bytes in memory) gathered from parts before they are written as one row group. A Parquet
# writer keeps every row group's metadata until it closes (measured: ~80 kB of the heap a row group
# for the two tables' ~50 column chunks), so a row group a part made the tables' memory grow with the
# number of parts. Larger row groups are also what Parquet readers prefer.
ROW_GROUP_BYTES = 1 << 20


class Tables:
    """runs.parquet and windows.parquet (at the temporary paths given), written while the batch runs:
    each part's rows as it comes in, only the first part of each log content, gathered into row
    groups of about ROW_GROUP_BYTES of windows. The windows with ground truth are counted on the way,
    so the summary never reads the windows table back."""

    def __init__(self, parts: Path, runs_path: Path, windows_path: Path):
        import pyarrow.parquet as pq

        self.parts = parts
        self.written: set[str] = set()  # keys whose rows are in the tables
        self.labelled = self.right = 0
        self._pending: dict[str, list[pl.DataFrame]] = {RUNS_SUFFIX: [], WINDOWS_SUFFIX: []}  # rows not written yet
        self._pending_bytes = 0
        self._writers = {suffix: pq.ParquetWriter(path, pl.DataFrame(schema=schema).to_arrow().schema,
                                                  compression="zstd")
                         for suffix, schema, path in ((RUNS_SUFFIX, RUN_SCHEMA, runs_path),
                                                      (WINDOWS_SUFFIX, WINDOW_SCHEMA, windows_path))}

    def add(self, name: str, keys: list[str]) -> None:
        """The rows of ``keys`` from part ``name``, leaving out the keys whose rows are in already."""
        keys = list(dict.fromkeys(k for k in keys if k not in self.written))
        if not keys:
            return
        # a part's columns are the tables' (parts of other code have other keys: never read here)
        rows = {suffix: pl.read_parquet(self.parts / f"{name}{suffix}").filter(pl.col("key").is_in(keys))
                .select(list(schema)) for suffix, schema in ((RUNS_SUFFIX, RUN_SCHEMA), (WINDOWS_SUFFIX, WINDOW_SCHEMA))}
        known = rows[WINDOWS_SUFFIX].filter(pl.col("truth_id").is_not_null() & (pl.col("truth_id") != OTHER_FAULT_ID)
                                            & pl.col("verdict").is_not_null())  # of the ten: a verdict can be right
        for suffix, table in rows.items():
            self._pending[suffix].append(table)
        self._pending_bytes += rows[WINDOWS_SUFFIX].estimated_size()
        self.written.update(keys)
        self.labelled += known.height
        self.right += int((known["verdict"] == known["truth_id"]).sum())
        if self._pending_bytes >= ROW_GROUP_BYTES:
            self._flush()

    def _flush(self) -> None:
        for suffix, writer in self._writers.items():
            rows = pl.concat(self._pending[suffix]) if self._pending[suffix] else pl.DataFrame()
            if rows.height:
                writer.write_table(rows.to_arrow())  # one row group (up to 1M rows)
            self._pending[suffix] = []
        self._pending_bytes = 0

    def close(self) -> float | None:
        """Finish both files; returns the window accuracy against ground truth (None without any)."""
        self._flush()
        for writer in self._writers.values():
            writer.close()
        return self.right / self.labelled if self.labelled else None


def summarise(runs_path: Path, window_accuracy: float | None) -> dict:
    """Counts per verdict and, with ground truth, accuracy, confusion, detection delay and localisation
    (lazy scans: the tables are never held whole)."""
    runs = pl.scan_parquet(runs_path)
    ok = runs.filter(pl.col("status") == "ok")
    counts = runs.select(pl.len().alias("runs"), (pl.col("status") == "ok").sum().alias("ok")).collect().row(0)
    verdicts = dict(ok.group_by("verdict").len().collect().iter_rows())
    messages = runs.filter(pl.col("status") != "ok").select("message").head(20).collect()
    out = {"runs": counts[0], "ok": counts[1], "errors": counts[0] - counts[1],
           "verdicts": {VERDICT_LABELS[VERDICT_IDS.index(v)]: n for v, n in
                        sorted(((v, n) for v, n in verdicts.items() if v is not None),
                               key=lambda kv: VERDICT_IDS.index(kv[0]))}
           | ({NO_VERDICT_LABEL: verdicts[None]} if None in verdicts else {}),  # no window with all its samples
           "error_messages": messages["message"].to_list(),
           "warning_messages": ok.filter(pl.col("message").is_not_null()).select("message").unique(maintain_order=True)
                                 .head(20).collect()["message"].to_list(),  # ok, with a note: cut off, another arm
           "beyond_calibration_runs": int(ok.filter(pl.col("beyond_calibration_s") > 0).select(pl.len()).collect().item())}
    judged = ok.filter(pl.col("truth").is_not_null() & pl.col("verdict").is_not_null())
    outside = judged.filter(pl.col("truth") == OTHER_FAULT_ID).select(
        pl.len().alias("runs"), (pl.col("verdict") != NORMAL.id).sum().alias("flagged"),
        (pl.col("verdict") == "unknown").sum().alias("unknown")).collect().row(0, named=True)
    if outside["runs"]:  # faults outside the ten (custom faults): flagged or not, no class to be right or wrong
        out.update(outside_runs=int(outside["runs"]), outside_flagged_runs=int(outside["flagged"]),
                   outside_unknown_runs=int(outside["unknown"]))
    labelled = judged.filter(pl.col("truth") != OTHER_FAULT_ID)
    pairs = labelled.group_by("truth", "verdict").len().collect()
    if pairs.height:
        # rows: the ten true classes; columns: the verdicts, unknown fault last
        cm = np.zeros((N_CLASSES, len(VERDICT_IDS)), int)
        for t, v, n in pairs.iter_rows():
            cm[FAULT_IDS.index(t), VERDICT_IDS.index(v)] += n
        faulty = pl.col("truth") != NORMAL.id
        c = labelled.select(
            pl.col("detection_delay_s").mean().alias("delay"), pl.col("detection_delay_s").is_not_null().sum().alias("detected"),
            (faulty & pl.col("detection_delay_s").is_null()).sum().alias("missed"),
            (faulty & (pl.col("fault_joint") == pl.col("truth_joint"))).sum().alias("localised"),
            faulty.sum().alias("faulty"), (~faulty & (pl.col("verdict") != NORMAL.id)).sum().alias("false_alarms"),
            # a window flagged that ended before the fault's onset: a false alarm in a faulty run
            (faulty & (pl.col("first_alarm_s") < pl.col("onset_s"))).sum().alias("pre_onset_alarms"),
        ).collect().row(0, named=True)
        out.update(run_accuracy=float(np.trace(cm[:, :N_CLASSES]) / cm.sum()), confusion=cm.tolist(),
                   classes=list(FAULT_IDS), verdict_classes=list(VERDICT_IDS),
                   window_accuracy=window_accuracy,
                   mean_detection_delay_s=float(c["delay"]) if c["detected"] else None,
                   detected_runs=int(c["detected"]), missed_faults=int(c["missed"]),
                   localised_runs=int(c["localised"]), faulty_runs=int(c["faulty"]),
                   normal_runs=int(cm[FAULT_IDS.index(NORMAL.id)].sum()),
                   false_alarm_runs=int(c["false_alarms"]), pre_onset_alarm_runs=int(c["pre_onset_alarms"]))
    return out
