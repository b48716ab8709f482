"""What is in a log: the facts behind ``jointdiag inspect``.

Every topic with its type and true message count (the records in the file, checked against
the file's own summary); every joint topic (JointState or JTC controller state) summarised on
its own; pairs of JointState topics that look like a leader and its follower; the arms the
options map (or auto-detection finds) with their signals; and the flags to pass to diagnose it.

Leader and follower: two JointState topics where one's joints are all among the other's, and
whose positions move together (mean correlation of the joints' positions >= PAIR_CORRELATION
at the best lag within +-PAIR_MAX_LAG_S, found from the velocities of the first minute). A topic named as
references are (``joint_command``, ``desired_joint_states``: never an arm) leads; else the one whose motion comes
first; at a lag under one sample, names decide (lead, leader, master, desired, command) and then which has no
effort. A gripper's own topic (every joint a gripper's) is no arm's reference; of an arm's references, the one
naming more of its joints is suggested.
"""

from __future__ import annotations

import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

from .decode import Decoded, is_joint_type
from .errors import LogError
from .faults import FAULTS
from .joint_log import Scanned, changing_joints, read_scanned
from .mapping import (AUTO, SUGGESTED, is_controller_state, is_gripper, is_joint_state, is_reference_name,
                      read_options)
from .timing import GAP_PERIODS, median_rate, onto
from .windows import resample

PAIR_CORRELATION = 0.9
PAIR_MAX_LAG_S = 0.5
PAIR_LAG_SEARCH_S = 60.0
PAIR_RATE_HZ = 100.0  # the grid pairs are compared on (at most)
LEADER_WORDS = ("lead", "leader", "master", "desired", "command", "target", "teleop")
_FIELD_SIGNALS = {"position": "reference", "velocity": "reference_velocity", "effort": "command"}


def describe_log(path: str | Path, **options) -> dict:
    """A JSON-ready description: topics, joint topics, leader/follower pairs, arms, flags, faults, metadata."""
    opts = read_options(**options)
    path = Path(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the note is in the description instead
        scanned = Scanned.of(path, opts)
    topics = scanned.topics
    decoded = {t: d for t, (typ, n) in sorted(topics.items()) if is_joint_type(typ) and n
               for d in [scanned.decoded(t)] if d is not None and len(d.time_ns)}
    joint_topics = [_topic_stats(t, topics[t][0], d, opts.time_source) for t, d in decoded.items()]
    pairs = _pairs({t: d for t, d in decoded.items() if is_joint_state(topics[t][0])}, opts.time_source)
    controllers = _controller_pairs(decoded, topics)
    asked = opts.joint_topic != AUTO or opts.reference_topic != AUTO or opts.joints is not None
    arms, note = [], None
    try:
        logs = read_scanned(scanned, opts)
    except LogError as err:
        if asked:
            raise  # the mapping asked for does not fit: bad input
        logs, note = [], str(err).removeprefix(f"{path}: ").replace(SUGGESTED, "")
    for log in logs:
        arms.append(_arm(log))
    flags, unread = _flags(arms, pairs, controllers, joint_topics, opts, scanned)
    events = logs[0].ground_truth if logs else []
    t0 = int(logs[0].time_ns[0]) if logs else 0
    faults = [{"joint": e.joint, "fault_id": e.fault_id,
               "name": FAULTS[e.class_index].name if e.class_index >= 0 else e.fault_id,
               "from_s": round((e.time_ns - t0) / 1e9, 6)} for e in events]
    summary = [s.summary_counts is not None for s in scanned.scans]
    return {
        "path": str(path),
        "topics": [{"topic": t, "type": typ, "messages": n} for t, (typ, n) in sorted(topics.items())],
        "counts_checked_against_summary": all(summary) and bool(summary),
        "joint_topics": joint_topics,
        "gap_rule": f"holes longer than {GAP_PERIODS:g} sample periods",
        "pairs": pairs + controllers,
        "arms": arms,
        "mapping_note": note if not unread or unread.endswith(f": {note}") else f"{note}; {unread}",
        "flags": flags,
        "ground_truth": faults,
        "metadata": {k: v for s in scanned.scans for k, v in s.metadata.items()},
        "warnings": scanned.notes + [w for lg in logs for w in lg.warnings if w not in scanned.notes],
    }


def _periods(time_ns: np.ndarray) -> tuple[float, float, list[tuple[float, float]]]:
    """Period jitter (std, ms, of the periods outside holes: a hole is reported as one), the longest period (ms)
    and the holes longer than GAP_PERIODS periods (s)."""
    if len(time_ns) < 2:
        return 0.0, 0.0, []
    t = np.sort(time_ns)
    dt = np.diff(t)
    rate = median_rate(t)
    wide = np.flatnonzero(dt > GAP_PERIODS * 1e9 / rate) if rate else []
    t0 = int(t[0])
    holes = [((int(t[k]) - t0) / 1e9, (int(t[k + 1]) - t0) / 1e9) for k in wide]
    steady = np.delete(dt, wide)
    return float((steady if len(steady) else dt).std() / 1e6), float(dt.max() / 1e6), holes


def _topic_stats(topic: str, typ: str, d: Decoded, time_source: str) -> dict:
    t = d.stamp_ns if time_source == "header" else d.time_ns
    order = np.argsort(t, kind="stable")
    jitter, longest, holes = _periods(t)
    js = is_joint_state(typ)
    carries = {(f if js else _FIELD_SIGNALS[f]): origin for f, origin in d.origin.items()}
    every = ("position", "velocity", "effort") if js else ("reference", "reference_velocity", "command")
    return {
        "topic": topic, "type": typ, "kind": "joint states" if js else "controller state",
        "joints": d.names, "samples": int(len(t)),
        "duration_s": round(float(t.max() - t.min()) / 1e9, 6),
        "rate_hz": round(median_rate(t[order]), 3),
        "period_jitter_ms": round(jitter, 4), "max_period_ms": round(longest, 4),
        "gaps": [{"start_s": round(a, 4), "end_s": round(b, 4)} for a, b in holes],
        "nonfinite_samples": d.nonfinite,
        "carries": carries,
        "empty": [f for f in every if f not in carries],
        "header_minus_log_time_ms": round(float(np.median(d.stamp_ns - d.time_ns)) / 1e6, 4),
        "joint_set_changes": changing_joints(t[order], d.named[order], d.names),
    }


def _grid(a: Decoded, b: Decoded, time_source: str, rate: float):
    ta = a.stamp_ns if time_source == "header" else a.time_ns
    tb = b.stamp_ns if time_source == "header" else b.time_ns
    lo, hi = max(ta.min(), tb.min()), min(ta.max(), tb.max())
    if hi - lo < 2e9:
        return None
    grid = lo + np.arange(int((hi - lo) * rate / 1e9)) * int(1e9 / rate)
    common = [n for n in a.names if n in b.names]

    def on_grid(d: Decoded, t: np.ndarray) -> np.ndarray:
        o = np.argsort(t, kind="stable")
        return onto(grid, t[o], d.values["position"][o][:, [d.names.index(n) for n in common]])

    return common, on_grid(a, ta), on_grid(b, tb)


def _corr(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Per column Pearson correlation over rows where both are finite (NaN for a constant column)."""
    ok = np.isfinite(x) & np.isfinite(y)
    n = ok.sum(axis=0)
    x, y = np.where(ok, x, 0.0), np.where(ok, y, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mx, my = x.sum(0) / n, y.sum(0) / n
        dx, dy = np.where(ok, x - mx, 0.0), np.where(ok, y - my, 0.0)
        sxx, syy = (dx * dx).sum(0), (dy * dy).sum(0)
        r = (dx * dy).sum(0) / np.sqrt(sxx * syy)
    spread = np.sqrt(np.minimum(sxx, syy) / np.maximum(n, 1))
    return np.where((n > 2) & (spread > 1e-9), r, np.nan)


def _lagged(x: np.ndarray, y: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """x[t] against y[t + k]."""
    return (x[:len(x) - k], y[k:]) if k >= 0 else (x[-k:], y[:len(y) + k])


def _pairs(decoded: dict[str, Decoded], time_source: str) -> list[dict]:
    """JointState topics that look like a leader and its follower (module docstring)."""
    out = []
    names = sorted(decoded)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            da, db = decoded[a], decoded[b]
            small, big = sorted((set(da.names), set(db.names)), key=len)
            if not small or not small <= big or "position" not in da.present or "position" not in db.present:
                continue
            if all(is_gripper(n) for n in small):  # a gripper's own topic: no arm's reference
                continue
            rate = min(PAIR_RATE_HZ, median_rate(np.sort(da.time_ns)), median_rate(np.sort(db.time_ns)))
            g = _grid(da, db, time_source, rate) if rate else None
            if g is None:
                continue
            common, pa, pb = g
            span = int(PAIR_LAG_SEARCH_S * rate)  # the lag is found on the first minute: enough, and cheap
            va, vb = np.diff(pa[:span], axis=0), np.diff(pb[:span], axis=0)
            lags = range(-int(PAIR_MAX_LAG_S * rate), int(PAIR_MAX_LAG_S * rate) + 1)
            score = [np.nanmean(c) if np.isfinite(c).any() else -1.0
                     for c in (_corr(*_lagged(va, vb, k)) for k in lags)]
            k = list(lags)[int(np.argmax(score))]
            r = _corr(*_lagged(pa, pb, k))
            if not np.isfinite(r).any() or np.nanmean(r) < PAIR_CORRELATION:
                continue
            leader, follower = _direction(a, b, k, da, db)
            lead_pos, follow_pos = (pa, pb) if leader == a else (pb, pa)
            offset = _finite_mean(follow_pos - lead_pos)
            out.append({"kind": "leader/follower", "leader": leader, "follower": follower, "joints": common,
                        "correlation": round(float(np.nanmean(r)), 4), "joint_correlation": _per_joint(common, r),
                        "lag_ms": round(abs(k) * 1e3 / rate, 1), "mean_offset": _per_joint(common, offset)})
    return out


def _per_joint(names: list[str], values: np.ndarray) -> dict:
    """{joint: value to 4 decimals}, None where there is no number (JSON has no NaN)."""
    return {n: None if np.isnan(v) else round(float(v), 4) for n, v in zip(names, values)}


def _finite_mean(x: np.ndarray) -> np.ndarray:
    """Per column mean over the finite rows; NaN for a column with none (a joint that never read a number)."""
    ok = np.isfinite(x)
    n = ok.sum(axis=0)
    return np.where(n > 0, np.where(ok, x, 0.0).sum(axis=0) / np.maximum(n, 1), np.nan)


def _direction(a: str, b: str, k: int, da: Decoded, db: Decoded) -> tuple[str, str]:
    """(leader, follower): a topic named as references are (which the reader never takes for an arm) leads; else
    who moves first; at no lag, names, then which one has no effort."""
    if is_reference_name(a) != is_reference_name(b):  # (a simulator's command can trail the motion by a sample)
        return (a, b) if is_reference_name(a) else (b, a)
    if k > 0:
        return a, b
    if k < 0:
        return b, a
    def hint(topic: str) -> int:
        return any(w in topic.lower() for w in LEADER_WORDS)
    if hint(a) != hint(b):
        return (a, b) if hint(a) else (b, a)
    if ("effort" in da.present) != ("effort" in db.present):
        return (b, a) if "effort" in da.present else (a, b)
    return a, b


def _controller_pairs(decoded: dict[str, Decoded], topics) -> list[dict]:
    """Controller states that name all of a JointState topic's joints: that arm's reference."""
    out = []
    for c, dc in decoded.items():
        if not is_controller_state(topics[c][0]):
            continue
        for t, dt in decoded.items():
            if is_joint_state(topics[t][0]) and dt.names and set(dt.names) <= set(dc.names):
                out.append({"kind": "controller", "leader": c, "follower": t, "joints": dt.names,
                            "gives": [_FIELD_SIGNALS[f] for f in dc.origin]})
    return out


def _arm(log) -> dict:
    res = resample(log)
    return {"joint_topic": log.topic, "reference_topic": log.reference_topic, "reference_unused": log.reference_unused,
            "reference_joints": list(log.reference_joints),
            "joints": log.names,
            "signals": list(log.signals), "sources": log.sources, "samples": len(log),
            "duration_s": round(log.duration_s, 6), "rate_hz": round(log.rate_hz, 3),
            "gaps": [{"joint": j, "start_s": round(a, 4), "end_s": round(b, 4)} for j, a, b in res.gaps]}


def _flags(arms: list[dict], pairs: list[dict], controllers: list[dict], joint_topics: list[dict], opts,
           scanned: Scanned) -> tuple[str, str | None]:
    """The mapping flags to diagnose the log: none where auto-detection reads every arm with a reference; else
    those given, with the reference found for an arm read without one (its best pair, and the joints both name:
    a gripper left out); where nothing was read, a suggestion from the pairs found (each follower with its best
    reference, grippers left out). A suggestion is made only where the log reads with it: no flag mends what
    else stops a reading (a clock set back); where nothing was read, why the suggestion does not read is returned
    beside it, for the note."""
    best: dict[str, dict] = {}
    def rank(p: dict) -> tuple[int, float]:  # more of the arm's joints, then (a leader arm beats a controller
        return len(p["joints"]), p.get("correlation", 0)  # state) the better correlation

    for p in pairs + controllers:
        q = best.get(p["follower"])
        if q is None or rank(p) > rank(q):
            best[p["follower"]] = p
    asked = opts.joint_topic != AUTO or opts.reference_topic != AUTO or opts.joints is not None
    if arms:
        topics = [a["joint_topic"] for a in arms]
        given = _flag_line(topics, [a["reference_topic"] for a in arms], list(opts.joints) if opts.joints else None)
        found = [None if a["reference_topic"] or t not in best else best[t] for a, t in zip(arms, topics)]
        if opts.joints is not None or not (any(found) or any(a["reference_joints"] for a in arms)):
            return (given if asked else ""), None
        refs = [a["reference_topic"] or (p["leader"] if p else None) for a, p in zip(arms, found)]
        named = [a["reference_joints"] or (p["joints"] if p else a["joints"]) for a, p in zip(arms, found)]
        followers, joints = topics, list(dict.fromkeys(n for js in named for n in js))
        if set(joints) == {n for a in arms for n in a["joints"]}:
            joints = None
    else:
        given = ""
        leaders = {p["leader"] for p in best.values()}
        followers = [t for t in best if t not in leaders]
        own = {j["topic"]: j["joints"] for j in joint_topics}
        if not followers:  # no reference in sight: every JointState topic an arm of its own
            followers = [j["topic"] for j in joint_topics if j["kind"] == "joint states"]
            refs, common = [None] * len(followers), [own[t] for t in followers]
        else:
            refs, common = [best[t]["leader"] for t in followers], [best[t]["joints"] for t in followers]
        keep = list(dict.fromkeys(n for js in common for n in js if not is_gripper(n)))
        joints = keep if set(keep) != {n for t in followers for n in own[t]} else None
    suggested = replace(opts, joint_topic=tuple(followers), reference_topic=tuple(refs) if all(refs) else AUTO,
                        joints=tuple(joints) if joints else None)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the reading's own warnings are in the description already
            read_scanned(scanned, suggested)
    except LogError as err:
        return given, None if arms else \
            f"read with {_flag_line(followers, refs, joints)}: {str(err).removeprefix(f'{scanned.path}: ')}"
    return _flag_line(followers, refs, joints), None


def _flag_line(arms: list[str], refs: list, joints: list[str] | None) -> str:
    if not arms:
        return ""
    parts = [f"--joint-topic {','.join(arms)}"]
    if all(refs):
        parts.append(f"--reference-topic {','.join(refs)}")
    if joints:
        parts.append(f"--joint-names {','.join(joints)}")
    return " ".join(parts)


def format_description(d: dict) -> str:
    lines = [d["path"]]
    for w in d["warnings"]:
        lines.append(f"  warning: {w}")
    lines.append("  topics" + (" (counts match the file's summary):" if d["counts_checked_against_summary"] else ":"))
    width = max([len(t["topic"]) for t in d["topics"]] or [0])
    twidth = max([len(t["type"]) for t in d["topics"]] or [0])
    for t in d["topics"]:
        lines.append(f"    {t['topic']:<{width}}  {t['type']:<{twidth}} {t['messages']:>9,} messages")
    if not d["joint_topics"]:
        lines.append("  no joint data (no sensor_msgs/msg/JointState or JointTrajectoryControllerState messages)")
    for j in d["joint_topics"]:
        lines.append(f"  {j['topic']} ({j['kind']}): {len(j['joints'])} joints ({', '.join(j['joints'])})")
        lines.append(f"    {j['samples']:,} samples over {j['duration_s']:.3f} s at {j['rate_hz']:g} Hz (median); "
                     f"period jitter {j['period_jitter_ms']:.3f} ms (std), longest period {j['max_period_ms']:.3f} ms")
        gaps = j["gaps"]
        lines.append(f"    gaps ({d['gap_rule']}): " + ("none" if not gaps else f"{len(gaps)}: " +
                     ", ".join(f"{g['start_s']:.2f}-{g['end_s']:.2f} s" for g in gaps[:6])
                     + (f" and {len(gaps) - 6} more" if len(gaps) > 6 else "")))
        lines.append(f"    carries {', '.join(j['carries']) or 'nothing'}" +
                     (f"; empty: {', '.join(j['empty'])}" if j["empty"] else "") +
                     f"; non-finite samples: {j['nonfinite_samples']:,}")
        if j["header_minus_log_time_ms"]:
            lines.append(f"    header stamps differ from log time by {j['header_minus_log_time_ms']:g} ms (median)")
        for c in j["joint_set_changes"]:
            lines.append(f"    joint set changes mid-log: {c}")
    if d["pairs"]:
        lines.append("  references found:")
        for p in d["pairs"]:
            if p["kind"] == "controller":
                lines.append(f"    {p['leader']} (controller state) -> {p['follower']}: gives {', '.join(p['gives'])}")
            else:
                lines.append(f"    {p['leader']} leads {p['follower']}: {len(p['joints'])} joints, position "
                             f"correlation {p['correlation']:.3f}, lag {p['lag_ms']:g} ms")
    if d["arms"]:
        lines.append("  arms to diagnose:")
        for a in d["arms"]:
            lines.append(f"    {a['joint_topic']}: {len(a['joints'])} joints, signals {', '.join(a['signals'])}"
                         + (f" (reference from {a['reference_topic']})" if a["reference_topic"] else
                            f" (no reference: {a['reference_unused']})" if a["reference_unused"] else
                            " (no reference)"))
            if a["gaps"]:
                lines.append("      gaps: " + ", ".join(f"{g['joint']} {g['start_s']:.2f}-{g['end_s']:.2f} s"
                                                       for g in a["gaps"][:6])
                             + (f" and {len(a['gaps']) - 6} more" if len(a["gaps"]) > 6 else ""))
    elif d["mapping_note"]:
        lines.append(f"  no arm chosen: {d['mapping_note']}")
    if d["flags"]:
        lines.append(f"  to diagnose it: jointdiag replay {d['path']} --model MODEL {d['flags']}")
    elif d["arms"]:
        lines.append("  to diagnose it: no flags needed")
    if d["ground_truth"]:
        lines.append("  ground truth:")
        for g in d["ground_truth"]:
            lines.append(f"    {g['from_s']:8.2f} s  {g['joint']}: {g['fault_id']} {g['name']}")
    for name, values in d["metadata"].items():
        lines.append(f"  metadata {name}:")
        for k, v in values.items():
            lines.append(f"    {k} = " + str(v).rstrip("\n").replace("\n", "\n      "))
    return "\n".join(lines)

