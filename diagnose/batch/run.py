"""``jointdiag batch``: diagnose many logs into Parquet tables, resumable, on a process pool or Ray.

An interrupted batch (Ctrl-C, a killed worker) keeps the parts of the chunks it finished, and the
same command run again processes only the logs no part holds. The first Ctrl-C stops the batch after
the chunks in hand and writes the tables of what finished; a second stops it at once (the parts are
kept, no table is written). ``DIR/runs.parquet`` and
``DIR/windows.parquet`` are written from the parts while the batch runs, one part at a time (the
parts of logs done earlier at the end), so memory grows little with the number of logs, and they
appear, complete, when the batch ends.
"""

from __future__ import annotations

import signal
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from replay import JointDiagError, atomic_path, find_log_paths, prepare_out_dir

from .engines import Job, LocalWorkers, WorkerDied, chunks, run_ray
from .parts import PARTS, Tables, content_key, done_keys, summarise

if TYPE_CHECKING:
    from ..diagnoser import Diagnoser


@dataclass
class BatchResult:
    out: Path
    total: int
    processed: int
    skipped: int
    errors: int
    seconds: float
    interrupted: str | None
    summary: dict


class _Stop(Exception):
    """Ctrl-C asked the batch to stop: raised between chunks, once the last chunk's rows are in the tables."""


@contextmanager
def _stop_on_sigint(tally: _Tally):
    """The first Ctrl-C asks the batch to stop after the chunks in hand (their rows reach the tables whole,
    never half); a second stops it at once, keeping the parts and writing no table. Only the main thread
    takes signals: elsewhere Ctrl-C works as usual."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.getsignal(signal.SIGINT)

    def ask(signum, frame):
        tally.stop = True
        signal.signal(signal.SIGINT, previous)

    signal.signal(signal.SIGINT, ask)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


class _Tally:
    """Counts finished logs for the progress bar and the summary, and hands each chunk's rows to the tables:
    a new part's at once, those of logs done in earlier runs (``deferred``, part -> keys) at the end, one
    read of each old part."""

    def __init__(self, total: int, progress: bool, tables: Tables):
        from tqdm import tqdm

        self.tables = tables
        self.done = self.errors = self.windows = self.skipped = 0
        self.deferred: dict[str, list[str]] = {}
        self.stop = False  # set by Ctrl-C (_stop_on_sigint)
        self.t0 = time.perf_counter()
        self.bar = tqdm(total=total, desc="batch", unit="log", disable=not progress or None, leave=False)

    def __call__(self, results: list[dict]) -> None:
        fresh: dict[str, list[str]] = {}
        for r in results:
            if r["status"] == "skipped":
                self.skipped += 1
                self.deferred.setdefault(r["part"], []).append(r["key"])
            else:
                fresh.setdefault(r["part"], []).append(r["key"])
                self.done += 1
                self.errors += r["status"] != "ok"
                self.windows += r["windows"] or 0
        for name, keys in fresh.items():
            self.tables.add(name, keys)
        rate = self.done / max(time.perf_counter() - self.t0, 1e-9)
        self.bar.set_postfix(errors=self.errors, rate=f"{rate:.1f} log/s")
        self.bar.update(len(results))
        if self.stop:
            raise _Stop


def _run_engine(todo: list[list[str]], job: Job, diag: Diagnoser, on_done, local: LocalWorkers | None,
                ray_address: str | None) -> str | None:
    """Run the chunks on the local workers or Ray; returns why it stopped early (None when it finished)."""
    try:
        if local:
            local.run(todo, diag, on_done)
        else:
            run_ray(todo, job, on_done, ray_address)
    except _Stop:
        return "interrupted"
    except WorkerDied as err:
        return str(err)
    return None


def run_batch(inputs, model_path: str | Path, out: str | Path, *, rrd: bool = False, workers: int = 1,
              engine: str = "local", ray_address: str | None = None, precision: str | None = None,
              progress: bool = True, read_options: dict | None = None) -> BatchResult:
    """Diagnose every log of ``inputs`` with the model into ``out``'s tables; see the module docstring.

    ``read_options`` (as ``replay.read_arm_logs`` takes them) map each log's topics; each arm is
    diagnosed on its own and gets its own run row (``topic`` column). ``precision`` ("fp32" / "bf16")
    replaces the checkpoint's."""
    if engine not in ("local", "ray"):
        raise JointDiagError(f"unknown engine {engine!r}; use local or ray")
    todo = find_log_paths(inputs)  # strings, not Paths: see find_log_paths
    if not todo:  # (before the folder is made: a batch of nothing leaves none)
        raise JointDiagError(f"{' '.join(map(str, inputs))}: no .mcap logs found")
    out = prepare_out_dir(out)
    parts = out / PARTS  # made, with rrd/, once the model reads: a batch that cannot start leaves no folder
    rrd_dir = str(out / "rrd") if rrd else None
    job = Job(str(model_path), precision, str(parts), rrd_dir, done_keys(parts), workers, read_options)
    local = LocalWorkers(job) if engine == "local" else None  # the helpers start before torch is imported here
    # The tables appear only when complete: a batch that fails leaves its parts, not half a table.
    with atomic_path(out / "runs.parquet") as runs_tmp, atomic_path(out / "windows.parquet") as windows_tmp:
        tables = Tables(parts, runs_tmp, windows_tmp)
        try:
            try:
                from ..diagnoser import Diagnoser

                diag = Diagnoser.load(model_path, precision)  # fail early, in one line, on a bad model
                diag.warn_if_uncalibrated(model_path)
                for folder in (parts, rrd_dir):
                    if folder:
                        Path(folder).mkdir(exist_ok=True)
                tally = _Tally(len(todo), progress, tables)
                try:
                    with _stop_on_sigint(tally):
                        interrupted = _run_engine(chunks(todo, workers), job, diag, tally, local, ray_address)
                finally:
                    tally.bar.close()
            finally:
                if local:
                    local.close()
            seconds = time.perf_counter() - tally.t0
            later = tally.deferred
            if interrupted:  # logs not reported may have parts: finished just now, or in earlier runs
                done = done_keys(parts)
                for p in todo:
                    key = content_key(p, diag.identity, read_options, diag.classifier.precision)[1]
                    if key not in tables.written and key in done:
                        later.setdefault(done[key], []).append(key)
            for name, keys in later.items():
                tables.add(name, keys)
        finally:
            window_accuracy = tables.close()
    summary = summarise(out / "runs.parquet", window_accuracy)
    summary.update(windows_per_s=tally.windows / seconds if seconds > 0 and tally.windows else None,
                   runs_per_s=tally.done / seconds if seconds > 0 and tally.done else None)
    return BatchResult(out, len(todo), tally.done, tally.skipped, tally.errors, seconds, interrupted, summary)
