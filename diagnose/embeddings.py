"""t-SNE maps of the network's views (input, every residual block, output).

At training time a class-balanced sample of training windows (the reference set) goes
through the network once; each view's features (per channel: the mean and the maximum over
time) are standardised and embedded in 2-D with openTSNE, and the reference features and
their map are stored in the checkpoint.

A new window is placed into a map the way t-SNE itself relates a point to the others: its
conditional affinities p(j | new) to the reference points, Gaussian in feature space with
the bandwidth found by bisection so that their perplexity is the map's, weight the reference
positions, and the window lands at that weighted mean. This is openTSNE's own
initialisation for ``transform`` without its gradient steps; those cost ~0.2 s a window and
a live replay has 10 maps to fill at every window.
"""

from __future__ import annotations

import numpy as np

REFERENCE_PER_CLASS = 60
PERPLEXITY = 30.0


def balanced_sample(y: np.ndarray, per_class: int = REFERENCE_PER_CLASS, seed: int = 0) -> np.ndarray:
    """Indices of up to ``per_class`` windows of every class present."""
    rng = np.random.default_rng(seed)
    idx = [rng.choice(np.flatnonzero(y == c), min(per_class, int((y == c).sum())), replace=False)
           for c in np.unique(y)]
    return np.sort(np.concatenate(idx))


def fit_maps(features: dict[str, np.ndarray], labels: np.ndarray, seed: int = 0,
             perplexity: float = PERPLEXITY) -> dict[str, dict]:
    """One 2-D t-SNE map per view; the dicts are what the checkpoint stores."""
    from openTSNE import TSNE

    maps = {}
    perplexity = float(min(perplexity, max(2.0, (len(labels) - 1) / 3)))
    for view, f in features.items():
        f = f.astype(np.float64)
        mean, std = f.mean(0), f.std(0)
        std[std < 1e-9] = 1.0
        z = (f - mean) / std
        emb = np.asarray(TSNE(perplexity=perplexity, random_state=seed, n_jobs=1).fit(z))
        maps[view] = {"mean": mean.astype(np.float32), "std": std.astype(np.float32),
                      "reference": z.astype(np.float32), "embedding": emb.astype(np.float32),
                      "labels": labels.astype(np.int64), "perplexity": perplexity}
    return maps


def _affinities(d2: np.ndarray, perplexity: float, iters: int = 40) -> np.ndarray:
    """Row-wise Gaussian affinities with the given perplexity (bisection on the precision)."""
    d2 = d2 - d2.min(1, keepdims=True)  # shift for stability; rows are normalised anyway
    target = np.log(perplexity)
    lo, hi = np.full(len(d2), 1e-10), np.full(len(d2), 1e10)
    beta = np.ones(len(d2))
    for _ in range(iters):
        p = np.exp(-d2 * beta[:, None])
        s = p.sum(1)
        entropy = np.log(s) + beta * (d2 * p).sum(1) / s
        too_flat = entropy > target  # too many neighbours: sharpen
        lo = np.where(too_flat, beta, lo)
        hi = np.where(too_flat, hi, beta)
        beta = np.where(hi < 1e10, (lo + hi) / 2, beta * 2)
    p = np.exp(-d2 * beta[:, None])
    return p / p.sum(1, keepdims=True)


def place(maps: dict[str, dict], features: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Positions [N, 2] of new windows in every map present in both ``maps`` and ``features``."""
    out = {}
    for view, m in maps.items():
        if view not in features:
            continue
        z = (features[view].astype(np.float32) - m["mean"]) / m["std"]
        ref = m["reference"]
        d2 = (z * z).sum(1)[:, None] + (ref * ref).sum(1)[None, :] - 2.0 * z @ ref.T
        p = _affinities(np.maximum(d2, 0.0).astype(np.float64), float(m["perplexity"]))
        out[view] = (p @ m["embedding"].astype(np.float64)).astype(np.float32)
    return out


def network_features(classifier, x: np.ndarray,
                     views: tuple[str, ...] | None = None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Probabilities and per-view features of network input ``x`` (all views, or those named in ``views``;
    a model without views: its input)."""
    if hasattr(classifier, "features"):
        return classifier.features(x, views=views)
    proba = classifier.predict_proba(x)
    return proba, {"input": np.concatenate([x.mean(-1), x.max(-1)], 1), "output": proba}


def view_features(diagnoser, x_raw: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Probabilities and per-view features of windows through a diagnoser (its normalisation first)."""
    return network_features(diagnoser.classifier, diagnoser.preprocess(x_raw))


def attach_maps(diagnoser, x_input: np.ndarray, y: np.ndarray, seed: int = 0) -> None:
    """Fit the reference maps on a balanced sample of training windows (as the network saw them)."""
    idx = balanced_sample(y, seed=seed)
    _, feats = network_features(diagnoser.classifier, x_input[idx])
    diagnoser.tsne = fit_maps(feats, y[idx], seed=seed)
