"""The Ray engine of ``jointdiag batch`` (the optional extra ``jointdiag[ray]``).

Ray Data runs :func:`diagnose.batch.analyse_log` on a pool of actors that each load the
model once; Ray streams the logs through them, so reading and decoding the next logs
overlaps with the model working on the current ones, and results are written as they come.
``address`` joins a running cluster (``ray start --head`` on one machine, ``ray start
--address ...`` on the others); without it a local Ray starts on 127.0.0.1.
"""

from __future__ import annotations

import os
from pathlib import Path


class _Analyser:
    """A Ray actor: the model, loaded once, applied to one log per call."""

    def __init__(self, model_path: str, parts: str, rrd_dir: str | None, threads: int):
        import torch

        from .checkpoint import Diagnoser

        torch.set_num_threads(threads)
        self.diag = Diagnoser.load(model_path)
        self.parts, self.rrd_dir = Path(parts), rrd_dir

    def __call__(self, batch: dict) -> dict:
        from .batch import process_one

        rows = [process_one(path, self.diag, self.parts, self.rrd_dir) for path in batch["path"]]
        return {k: [r[k] for r in rows] for k in ("key", "status", "windows")}


def run_with_ray(ray, todo, model_path: str, parts: str, rrd_dir: str | None, workers: int, on_done,
                 address: str | None) -> None:
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    started = False
    if not ray.is_initialized():
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=max(workers, 1), include_dashboard=False, log_to_driver=False,
                     _node_ip_address="127.0.0.1")
        started = True
    try:
        ctx = ray.data.DataContext.get_current()
        ctx.enable_progress_bars = False
        ds = ray.data.from_items([{"path": p} for p in todo],
                                 override_num_blocks=max(1, min(len(todo), 4 * workers)))
        threads = max(1, (os.cpu_count() or 1) // max(1, workers))
        out = ds.map_batches(_Analyser, batch_size=1, compute=ray.data.ActorPoolStrategy(size=max(1, workers)),
                             fn_constructor_kwargs={"model_path": model_path, "parts": parts, "rrd_dir": rrd_dir,
                                                    "threads": threads}, num_cpus=1)
        for row in out.iter_rows():
            on_done({"key": row["key"], "status": row["status"], "windows": row["windows"]})
    finally:
        if started:
            ray.shutdown()
