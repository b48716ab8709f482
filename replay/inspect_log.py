"""What is in a log: the facts behind ``jointdiag inspect``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .faults import FAULTS
from .joint_log import read_joint_log
from .windows import GAP_PERIODS, resample


def describe_log(path: str | Path, **read_options) -> dict:
    """A JSON-ready description: topics, joints, timing, gaps, faults, metadata."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the note is in the description instead
        log = read_joint_log(path, **read_options)
    dt = np.diff(log.time_ns) / 1e9
    res = resample(log)
    faults = []
    for e in log.ground_truth:
        name = FAULTS[e.class_index].name if e.class_index >= 0 else e.fault_id
        faults.append({"joint": e.joint, "fault_id": e.fault_id, "name": name,
                       "from_s": round((e.time_ns - int(log.time_ns[0])) / 1e9, 6)})
    return {
        "path": str(log.path),
        "topics": [{"topic": t, "type": typ, "messages": n} for t, (typ, n) in sorted(log.topics.items())],
        "joints": log.names,
        "samples": len(log),
        "duration_s": round(log.duration_s, 6),
        "rate_hz": round(log.rate_hz, 3),
        "period_jitter_ms": round(float(dt.std() * 1e3), 4) if len(dt) else 0.0,
        "max_period_ms": round(float(dt.max() * 1e3), 4) if len(dt) else 0.0,
        "gaps": [{"joint": j, "start_s": round(a, 4), "end_s": round(b, 4)} for j, a, b in res.gaps],
        "gap_rule": f"holes longer than {GAP_PERIODS:g} sample periods",
        "nonfinite_samples": log.nonfinite,
        "header_minus_log_time_ms": round(float(np.median(log.header_stamp_ns - log.time_ns)) / 1e6, 4),
        "has_command": log.reference is not None,
        "ground_truth": faults,
        "metadata": log.metadata,
        "warnings": log.warnings,
    }


def format_description(d: dict) -> str:
    lines = [d["path"]]
    for w in d["warnings"]:
        lines.append(f"  warning: {w}")
    lines.append("  topics:")
    width = max(len(t["topic"]) for t in d["topics"])
    for t in d["topics"]:
        lines.append(f"    {t['topic']:<{width}}  {t['type']:<40} {t['messages']:>9,} messages")
    lines.append(f"  joints: {', '.join(d['joints'])} ({len(d['joints'])})")
    lines.append(f"  samples: {d['samples']:,} over {d['duration_s']:.3f} s at {d['rate_hz']:g} Hz (median); "
                 f"period jitter {d['period_jitter_ms']:.3f} ms (std), longest period {d['max_period_ms']:.3f} ms")
    if d["header_minus_log_time_ms"]:
        lines.append(f"  header stamps differ from log time by {d['header_minus_log_time_ms']:g} ms (median)")
    gaps = d["gaps"]
    lines.append(f"  gaps ({d['gap_rule']}): " + ("none" if not gaps else
                 ", ".join(f"{g['joint']} {g['start_s']:.2f}-{g['end_s']:.2f} s" for g in gaps[:10])
                 + (f" and {len(gaps) - 10} more" if len(gaps) > 10 else "")))
    lines.append(f"  non-finite samples: {d['nonfinite_samples']:,}")
    lines.append(f"  reference and command: {'yes' if d['has_command'] else 'no'}")
    if d["ground_truth"]:
        lines.append("  ground truth:")
        for g in d["ground_truth"]:
            lines.append(f"    {g['from_s']:8.2f} s  {g['joint']}: {g['fault_id']} {g['name']}")
    for name, values in d["metadata"].items():
        lines.append(f"  metadata {name}:")
        for k, v in values.items():
            lines.append(f"    {k} = {v}")
    return "\n".join(lines)
