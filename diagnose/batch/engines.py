"""Where the chunks of a batch are analysed: local processes, or Ray (the extra ``jointdiag[ray]``).

A chunk is a run of logs (:func:`chunks`): one task, one part. Every worker loads the model once and
runs torch on one thread (``diagnose.cpu.BATCH_WORKER_THREADS``): N workers use N cores.

Local (:class:`LocalWorkers`): ``workers - 1`` helper processes start first, before the main
process imports torch, so that they import it (~3 s a process here) while it does; the main
process is then a worker too, instead of waiting for a pool of fresh processes to pay for their
start. The helpers take chunks from a queue that the main process keeps at most two chunks deep per
helper; it does the other chunks itself, and when they run out it takes back the queued chunks no
helper has started, so the batch ends at most one chunk after the last one a helper began.

Ray: Ray Data runs :func:`~diagnose.batch.analyse.process_chunk` on a pool of actors and streams
the chunks through them. ``address`` joins a running cluster (``ray start --head`` on one machine,
``ray start --address ...`` on the others); without it a local Ray starts on 127.0.0.1.
"""

from __future__ import annotations

import os
import queue
import signal
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from replay import JointDiagError

from ..cpu import BATCH_WORKER_THREADS, set_torch_threads
from .analyse import process_chunk

if TYPE_CHECKING:
    from ..diagnoser import Diagnoser

CHUNKS_PER_WORKER = 16  # about this many chunks a worker: enough to even out the end, and few parts
CHUNK_BYTES = 8 << 20  # log data in a chunk at most (~0.3 s of work here): what an interruption can lose a worker
RESULT_FIELDS = ("key", "status", "windows", "part")


@dataclass
class Job:
    """What every worker of a batch needs."""

    model_path: str
    precision: str | None  # None: the checkpoint's
    parts: str
    rrd_dir: str | None
    done: dict[str, str]  # key -> part of the logs finished earlier
    workers: int
    read_options: dict | None = None  # as replay.read_arm_logs takes them


class WorkerDied(RuntimeError):
    """A helper process ended without being asked to (killed, out of memory)."""


def chunks(paths: list[str], workers: int) -> list[list[str]]:
    """The logs in order, in about CHUNKS_PER_WORKER chunks a worker of equal log data (at most
    CHUNK_BYTES each). Their number, not the number of logs, sets the parts the tables are rebuilt
    from (each part costs ~60 kB of row-group metadata there); more, smaller chunks would cost more."""
    sizes = [_size(p) for p in paths]
    target = min(CHUNK_BYTES, max(1, sum(sizes) // (CHUNKS_PER_WORKER * workers)))
    out, chunk, size = [], [], 0
    for path, n in zip(paths, sizes):
        chunk.append(path)
        size += n
        if size >= target:
            out.append(chunk)
            chunk, size = [], 0
    return out + [chunk] if chunk else out


def _size(path: str) -> int:
    try:
        if os.path.isdir(path):  # a rosbag2 folder
            return sum(e.stat().st_size for e in os.scandir(path) if e.is_file())
        return os.stat(path).st_size
    except OSError:  # analyse_log reports it
        return 0


_WORKER: dict = {}


def _start(job: Job, diag: Diagnoser | None = None) -> None:
    """A worker's set-up: one torch thread, and the model, loaded once."""
    from ..diagnoser import Diagnoser  # torch: imported here, after the helpers have started

    set_torch_threads(requested=BATCH_WORKER_THREADS)
    _WORKER.update(job=job, diag=diag or Diagnoser.load(job.model_path, job.precision))


def _work(chunk: list[str]) -> list[dict]:
    job = _WORKER["job"]
    return process_chunk(chunk, _WORKER["diag"], Path(job.parts), job.rrd_dir, job.done, job.read_options)


def _serve(job: Job, tasks, results) -> None:
    """A helper process: chunks from ``tasks``, each answered on ``results``, until it is ended."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole process group: the main one decides
    try:
        _start(job)
        while True:
            results.put((True, _work(tasks.get())))
    except BaseException as err:  # noqa: BLE001 - handed to the main process, which raises it
        results.put((False, err))


class LocalWorkers:
    """This process and ``job.workers - 1`` helpers (started at once, before anything imports torch)."""

    def __init__(self, job: Job):
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        self.job = job
        self.tasks, self.results = ctx.Queue(), ctx.Queue()
        self.procs = [ctx.Process(target=_serve, args=(job, self.tasks, self.results), daemon=True)
                      for _ in range(job.workers - 1)]
        for p in self.procs:
            p.start()

    def run(self, todo: list[list[str]], diag: Diagnoser, on_done) -> None:
        """The chunks on this process and the helpers; ``on_done`` gets each chunk's results."""
        _start(self.job, diag)
        helpers = len(self.procs)
        queued = 0  # chunks put on the queue, neither answered nor taken back

        def answer(block: bool) -> bool:
            nonlocal queued
            try:
                ok, payload = self.results.get(timeout=0.5) if block else self.results.get_nowait()
            except queue.Empty:
                if any(p.exitcode is not None for p in self.procs):
                    raise WorkerDied("a worker died") from None
                return False
            if not ok:
                raise payload
            queued -= 1
            on_done(payload)
            return True

        for chunk in todo:
            while queued and answer(block=False):
                pass
            if queued < 2 * helpers:
                self.tasks.put(chunk)
                queued += 1
            else:
                on_done(_work(chunk))
        while queued:  # take back the chunks no helper has started
            try:
                chunk = self.tasks.get_nowait()
            except queue.Empty:
                break
            queued -= 1
            on_done(_work(chunk))
        while queued:
            answer(block=True)

    def close(self) -> None:
        """End the helpers: every chunk is answered (or the batch stopped), none holds work worth waiting for."""
        for p in self.procs:
            p.terminate()
        for p in self.procs:
            p.join()
        self.tasks.cancel_join_thread()


class _Analyser:
    """A Ray actor: the model, loaded once, applied to one chunk per call."""

    def __init__(self, job: Job):
        _start(job)

    def __call__(self, batch: dict) -> dict:
        rows = [r for chunk in batch["paths"] for r in _work([str(p) for p in chunk])]
        return {k: [r[k] for r in rows] for k in RESULT_FIELDS}


def run_ray(todo: list[list[str]], job: Job, on_done, address: str | None) -> None:
    """Ray Data: the chunks streamed through an actor pool, results handed on as they come."""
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
            ray.init(num_cpus=max(job.workers, 1), include_dashboard=False, log_to_driver=False,
                     _node_ip_address="127.0.0.1")
        started = True
    try:
        ctx = ray.data.DataContext.get_current()
        ctx.enable_progress_bars = False
        ds = ray.data.from_items([{"paths": c} for c in todo],
                                 override_num_blocks=max(1, min(len(todo), 4 * job.workers)))
        out = ds.map_batches(_Analyser, batch_size=1, compute=ray.data.ActorPoolStrategy(size=max(1, job.workers)),
                             fn_constructor_kwargs={"job": job}, num_cpus=1)
        # Whole blocks (a chunk's results each), not rows: the tables read a part once for its chunk.
        for block in out.iter_batches(batch_size=None, batch_format="pyarrow"):
            on_done(block.select(list(RESULT_FIELDS)).to_pylist())
    finally:
        if started:
            ray.shutdown()
