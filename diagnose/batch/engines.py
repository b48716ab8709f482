"""Where the logs of a batch are analysed: a local process pool, or Ray (the extra ``jointdiag[ray]``).

Both load the model once per worker and give each worker its share of the cores for torch.
Ray Data runs :func:`~diagnose.batch.analyse.process_one` on a pool of actors; Ray streams the logs
through them, so reading and decoding the next logs overlaps with the model working on the
current ones. ``address`` joins a running cluster (``ray start --head`` on one machine, ``ray
start --address ...`` on the others); without it a local Ray starts on 127.0.0.1.
"""

from __future__ import annotations

import os
from pathlib import Path

from replay import JointDiagError

from ..cpu import set_torch_threads
from ..diagnoser import Diagnoser
from .analyse import process_one

_WORKER: dict = {}


def _init_worker(model_path: str, workers: int) -> None:
    """A worker's set-up: its share of the cores, and the model, loaded once."""
    set_torch_threads(workers)
    _WORKER["diag"] = Diagnoser.load(model_path)


def _work(path: str, parts: str, rrd_dir: str | None, read_options: dict | None) -> dict:
    return process_one(path, _WORKER["diag"], Path(parts), rrd_dir, read_options)


def run_local(todo: list[str], model_path: str, parts: Path, rrd_dir: str | None, workers: int, on_done,
              read_options: dict | None = None) -> None:
    """A process pool, the model loaded once per worker; hashing is done in the workers too."""
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    if workers == 1:  # no pool to pay for
        _init_worker(model_path, workers)
        for path in todo:
            on_done(_work(path, str(parts), rrd_dir, read_options))
        return
    with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=_init_worker,
                             initargs=(model_path, workers)) as pool:
        pending, queue = set(), list(todo)
        try:
            while queue or pending:
                while queue and len(pending) < 2 * workers:  # a bounded queue: memory stays flat
                    pending.add(pool.submit(_work, queue.pop(0), str(parts), rrd_dir, read_options))
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    on_done(f.result())
        except BaseException:
            for f in pending:
                f.cancel()
            pool.shutdown(wait=False, cancel_futures=True)
            raise


class _Analyser:
    """A Ray actor: the model, loaded once, applied to one log per call."""

    def __init__(self, model_path: str, parts: str, rrd_dir: str | None, workers: int, read_options: dict | None):
        _init_worker(model_path, workers)
        self.parts, self.rrd_dir, self.read_options = Path(parts), rrd_dir, read_options

    def __call__(self, batch: dict) -> dict:
        rows = [process_one(path, _WORKER["diag"], self.parts, self.rrd_dir, self.read_options)
                for path in batch["path"]]
        return {k: [r[k] for r in rows] for k in ("key", "status", "windows")}


def run_ray(todo, model_path: str, parts: Path, rrd_dir: str | None, workers: int, on_done,
            address: str | None, read_options: dict | None = None) -> None:
    """Ray Data: the logs streamed through an actor pool, results handed on as they come."""
    try:
        import ray
    except ImportError:
        raise JointDiagError("the ray engine needs the extra: pip install 'jointdiag[ray]'") from None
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
        out = ds.map_batches(_Analyser, batch_size=1, compute=ray.data.ActorPoolStrategy(size=max(1, workers)),
                             fn_constructor_kwargs={"model_path": model_path, "parts": str(parts),
                                                    "rrd_dir": rrd_dir, "workers": workers,
                                                    "read_options": read_options}, num_cpus=1)
        for row in out.iter_rows():
            on_done({"key": row["key"], "status": row["status"], "windows": row["windows"]})
    finally:
        if started:
            ray.shutdown()
