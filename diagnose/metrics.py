"""Accuracy, per-class precision and recall, the confusion matrix (rows = true class), and the
detection and localisation metrics of the health check."""

from __future__ import annotations

import numpy as np

from replay import FAULTS, N_CLASSES, NORMAL_CLASS, OTHER_FAULT, UNKNOWN_CLASS, VERDICT_IDS


def confusion(y_true: np.ndarray, y_pred: np.ndarray, columns: int = N_CLASSES) -> np.ndarray:
    return np.bincount(columns * np.asarray(y_true) + np.asarray(y_pred),
                       minlength=N_CLASSES * columns).reshape(N_CLASSES, columns)


def evaluate_predictions(y_true: np.ndarray, proba: np.ndarray) -> dict:
    """The metrics of the network's top class, as a JSON-ready dict."""
    return evaluate_classes(y_true, proba.argmax(1))


def evaluate_verdicts(y_true: np.ndarray, verdict: np.ndarray, proba: np.ndarray, health: np.ndarray,
                      threshold: float | None, run: np.ndarray, joint: np.ndarray) -> dict:
    """The verdicts' metrics (ten classes and unknown fault) beside the network's, detection and localisation;
    windows of faults outside the ten (``OTHER_FAULT``) apart: flagged or not, no class is theirs."""
    y_true, verdict = np.asarray(y_true), np.asarray(verdict)
    other = y_true == OTHER_FAULT
    outside = {"windows": int(other.sum()), "flagged": float((verdict[other] != NORMAL_CLASS).mean()) if other.any()
               else None, "unknown": float((verdict[other] == UNKNOWN_CLASS).mean()) if other.any() else None}
    y_true, verdict, proba, health, run, joint = (a[~other] for a in (y_true, verdict, np.asarray(proba),
                                                                      np.asarray(health), np.asarray(run),
                                                                      np.asarray(joint)))
    m = evaluate_classes(y_true, verdict, columns=len(VERDICT_IDS))
    m["outside"] = outside
    m["network_accuracy"] = evaluate_predictions(y_true, proba)["accuracy"]
    fault, normal = y_true != NORMAL_CLASS, y_true == NORMAL_CLASS
    alarm = verdict != NORMAL_CLASS
    m["health"] = {"threshold": threshold,
                   "fault_windows_detected": float(alarm[fault].mean()) if fault.any() else None,
                   "normal_windows_false_alarms": float(alarm[normal].mean()) if normal.any() else None,
                   "fault_windows_unknown": float((verdict[fault] == UNKNOWN_CLASS).mean()) if fault.any() else None,
                   "median_score_normal": float(np.median(health[normal])) if normal.any() else None,
                   "median_score_fault": float(np.median(health[fault])) if fault.any() else None}
    named = faulty = 0
    for r in np.unique(run):  # localisation: the joint with most fault verdicts is the faulty one
        mine = run == r
        if not fault[mine].any():
            continue
        faulty += 1
        true_joint = np.bincount(joint[mine][fault[mine]]).argmax()
        alarms = np.bincount(joint[mine][alarm[mine]], minlength=joint.max() + 1)
        named += int(alarms.any() and alarms.argmax() == true_joint)
    m["localisation"] = {"faulty_runs": faulty, "joint_named": named,
                         "share": named / faulty if faulty else None}
    return m


def evaluate_classes(y_true: np.ndarray, y_pred: np.ndarray, columns: int = N_CLASSES) -> dict:
    """Accuracy, per-class precision, recall and F1, and the confusion matrix of class indices."""
    y_true, y_pred = np.asarray(y_true), np.asarray(y_pred)
    cm = confusion(y_true, y_pred, columns)
    per_class = {}
    for i, f in enumerate(FAULTS):
        tp, predicted, actual = cm[i, i], cm[:, i].sum(), cm[i].sum()
        precision = tp / predicted if predicted else None
        recall = tp / actual if actual else None
        f1 = (2 * precision * recall / (precision + recall)
              if precision is not None and recall is not None and precision + recall > 0 else None)
        per_class[f.id] = {"name": f.name, "precision": precision and float(precision),
                           "recall": recall and float(recall), "f1": f1 and float(f1), "support": int(actual)}
    return {"accuracy": float((y_pred == y_true).mean()) if len(y_true) else None, "windows": int(len(y_true)),
            "per_class": per_class, "confusion": cm.tolist(), "classes": [f.id for f in FAULTS],
            "columns": list(VERDICT_IDS[:columns])}


def format_metrics(m: dict) -> str:
    pct = lambda v: "-" if v is None else f"{100 * v:.2f} %"  # noqa: E731
    lines = [f"accuracy {pct(m['accuracy'])} over {m['windows']:,} windows of the ten classes", "",
             f"{'class':<30} {'precision':>9} {'recall':>7} {'windows':>8}"]
    for fid, c in m["per_class"].items():
        if not c["support"] and not c["precision"]:
            continue
        p = "-" if c["precision"] is None else f"{100 * c['precision']:.1f}"
        r = "-" if c["recall"] is None else f"{100 * c['recall']:.1f}"
        lines.append(f"{fid + ' ' + c['name']:<30} {p:>9} {r:>7} {c['support']:>8,}")
    if "health" in m:
        h, loc = m["health"], m["localisation"]
        lines[0] += f" (the network alone: {pct(m['network_accuracy'])})"
        o = m["outside"]
        outside = [f"faults outside the ten: {o['windows']:,} windows, {pct(o['flagged'])} with a fault verdict, "
                   f"{pct(o['unknown'])} unknown fault"] if o["windows"] else []
        lines[1:1] = ["", f"health check (threshold {h['threshold']:.3g}): fault windows detected "
                      f"{pct(h['fault_windows_detected'])}, normal windows with a fault verdict "
                      f"{pct(h['normal_windows_false_alarms'])}, fault windows called unknown "
                      f"{pct(h['fault_windows_unknown'])}",
                      f"faulty joint named in {loc['joint_named']} of {loc['faulty_runs']} faulty runs", *outside]
    lines += ["", "confusion (rows: true class, columns: predicted)",
              "       " + "".join(f"{fid:>8}" for fid in m["columns"])]
    for fid, row in zip(m["classes"], m["confusion"]):
        lines.append(f"{fid:>6} " + "".join(f"{v:>8}" for v in row))
    return "\n".join(lines)
