"""Accuracy, per-class precision and recall, and the confusion matrix (rows = true class)."""

from __future__ import annotations

import numpy as np

from replay import FAULTS, N_CLASSES


def confusion(y_true: np.ndarray, y_pred: np.ndarray) -> np.ndarray:
    return np.bincount(N_CLASSES * np.asarray(y_true) + np.asarray(y_pred),
                       minlength=N_CLASSES * N_CLASSES).reshape(N_CLASSES, N_CLASSES)


def evaluate_predictions(y_true: np.ndarray, proba: np.ndarray) -> dict:
    """The metrics as a JSON-ready dict."""
    y_true = np.asarray(y_true)
    y_pred = proba.argmax(1)
    cm = confusion(y_true, y_pred)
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
            "per_class": per_class, "confusion": cm.tolist(), "classes": [f.id for f in FAULTS]}


def format_metrics(m: dict) -> str:
    lines = [f"accuracy {100 * m['accuracy']:.2f} % over {m['windows']:,} windows", "",
             f"{'class':<30} {'precision':>9} {'recall':>7} {'windows':>8}"]
    for fid, c in m["per_class"].items():
        if not c["support"] and not c["precision"]:
            continue
        p = "-" if c["precision"] is None else f"{100 * c['precision']:.1f}"
        r = "-" if c["recall"] is None else f"{100 * c['recall']:.1f}"
        lines.append(f"{fid + ' ' + c['name']:<30} {p:>9} {r:>7} {c['support']:>8,}")
    lines += ["", "confusion (rows: true class, columns: predicted)",
              "       " + "".join(f"{fid:>6}" for fid in m["classes"])]
    for fid, row in zip(m["classes"], m["confusion"]):
        lines.append(f"{fid:>6} " + "".join(f"{v:>6}" for v in row))
    return "\n".join(lines)
