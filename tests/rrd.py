"""Read .rrd files back with Rerun's own reader into numpy, per entity."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import rerun.chunk as rc


def read_rrd(path) -> tuple[list, dict[str, dict[str, list]]]:
    """(store entries, entity -> column name -> list of per-row python values), rows sorted by time."""
    reader = rc.RrdReader(path)
    out: dict[str, dict[str, list]] = {}
    for chunk in reader.stream():
        batch = chunk.to_record_batch()
        cols = out.setdefault(str(chunk.entity_path), {})
        for name in batch.schema.names:
            col = batch.column(name)
            if pa.types.is_duration(col.type) or pa.types.is_timestamp(col.type):
                col = col.cast(pa.int64())  # nanoseconds, exactly
            cols.setdefault(name, []).extend(col.to_pylist())
    for cols in out.values():
        if "time" in cols and cols["time"] and cols["time"][0] is not None:
            order = np.argsort([t for t in cols["time"]], kind="stable")
            for name in cols:
                if len(cols[name]) == len(order):
                    cols[name] = [cols[name][i] for i in order]
    return reader.recordings(), out


def seconds(values) -> np.ndarray:
    """Rerun duration cells (int nanoseconds) as float seconds."""
    return np.asarray(values, np.float64) / 1e9
