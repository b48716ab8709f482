"""Time bases: the gap rule, median rates, and moving samples onto another clock without bridging holes."""

from __future__ import annotations

import numpy as np

GAP_PERIODS = 3.0  # a hole longer than this many sample periods is a gap, not interpolated across


def median_rate(time_ns: np.ndarray) -> float:
    """Median sample rate in Hz (0 with fewer than two distinct times)."""
    dt = np.diff(time_ns)
    dt = dt[dt > 0]
    return float(1e9 / np.median(dt)) if len(dt) else 0.0


def onto(target_ns: np.ndarray, source_ns: np.ndarray, values: np.ndarray,
         gap_periods: float = GAP_PERIODS) -> np.ndarray:
    """``values`` [N, J] sampled at ``source_ns`` (sorted), linearly interpolated at ``target_ns``.

    Per column only finite samples count; a target time inside a hole longer than
    ``gap_periods`` source periods, or outside the column's first and last sample, is NaN:
    another topic's hole stays a hole instead of being drawn over.
    """
    out = np.full((len(target_ns), values.shape[1]), np.nan)
    rate = median_rate(source_ns)
    max_hole = gap_periods * 1e9 / rate if rate else np.inf
    t0 = int(target_ns[0]) if len(target_ns) else 0
    tt = (target_ns - t0).astype(np.float64)
    for j in range(values.shape[1]):
        ok = np.isfinite(values[:, j])
        ts = (source_ns[ok] - t0).astype(np.float64)
        if len(ts) < 2:
            continue
        col = np.interp(tt, ts, values[ok, j], left=np.nan, right=np.nan)
        k = np.clip(np.searchsorted(ts, tt, side="right"), 1, len(ts) - 1)
        col[(ts[k] - ts[k - 1] > max_hole) & (tt != ts[k - 1]) & (tt != ts[k])] = np.nan  # samples themselves stay
        out[:, j] = col
    return out
