"""``jointdiag batch``: diagnose many logs into Parquet tables, resumable, on a process pool or Ray.

An interrupted batch (Ctrl-C, a killed worker) keeps the parts of the logs it finished, and the
same command run again processes only the logs without a part. ``DIR/runs.parquet`` and
``DIR/windows.parquet`` are rebuilt from the parts at the end, streaming, so memory does not
grow with the number of logs.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from replay import JointDiagError, find_logs, prepare_out_dir

from ..diagnoser import Diagnoser
from .engines import run_local, run_ray
from .parts import PARTS, consolidate, content_key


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


class _Tally:
    """Counts finished logs for the progress bar and the summary."""

    def __init__(self, total: int, progress: bool):
        from tqdm import tqdm

        self.done = self.errors = self.windows = self.skipped = 0
        self.keys: list[str] = []
        self.t0 = time.perf_counter()
        self.bar = tqdm(total=total, desc="batch", unit="log", disable=not progress or None, leave=False)

    def __call__(self, r: dict) -> None:
        self.keys.append(r["key"])
        if r["status"] == "skipped":
            self.skipped += 1
        else:
            self.done += 1
            self.errors += r["status"] != "ok"
            self.windows += r["windows"] or 0
            rate = self.done / max(time.perf_counter() - self.t0, 1e-9)
            self.bar.set_postfix(errors=self.errors, rate=f"{rate:.1f} log/s")
        self.bar.update()


def _run_engine(engine: str, todo, model_path, parts, rrd_dir, workers, on_done, ray_address,
                read_options) -> str | None:
    """Run the logs on the engine; returns why it stopped early (None when it finished)."""
    try:
        if engine == "ray":
            run_ray(todo, str(model_path), parts, rrd_dir, workers, on_done, ray_address, read_options)
        elif engine == "local":
            run_local(todo, str(model_path), parts, rrd_dir, workers, on_done, read_options)
        else:
            raise JointDiagError(f"unknown engine {engine!r}; use local or ray")
    except KeyboardInterrupt:
        return "interrupted"
    except Exception as err:  # noqa: BLE001 - e.g. BrokenProcessPool: a worker was killed
        from concurrent.futures.process import BrokenProcessPool

        if not isinstance(err, BrokenProcessPool):
            raise
        return "a worker died"
    return None


def run_batch(inputs, model_path: str | Path, out: str | Path, *, rrd: bool = False, workers: int = 1,
              engine: str = "local", ray_address: str | None = None, progress: bool = True,
              read_options: dict | None = None) -> BatchResult:
    """Diagnose every log of ``inputs`` with the model into ``out``'s tables; see the module docstring.

    ``read_options`` (as ``replay.read_arm_logs`` takes them) map each log's topics; each arm is
    diagnosed on its own and gets its own run row (``topic`` column)."""
    out = prepare_out_dir(out)
    parts = out / PARTS
    parts.mkdir(exist_ok=True)
    rrd_dir = None
    if rrd:
        rrd_dir = str(out / "rrd")
        Path(rrd_dir).mkdir(exist_ok=True)
    diag = Diagnoser.load(model_path)  # fail early, in one line, on a bad model
    logs = find_logs(inputs)
    if not logs:
        raise JointDiagError(f"{' '.join(map(str, inputs))}: no .mcap logs found")
    todo = [str(p) for p in logs]
    tally = _Tally(len(todo), progress)
    try:
        interrupted = _run_engine(engine, todo, model_path, parts, rrd_dir, workers, tally, ray_address,
                                  read_options)
    finally:
        tally.bar.close()
    seconds = time.perf_counter() - tally.t0
    keys = tally.keys
    if interrupted:  # logs never reached still have their finished parts from earlier runs
        known = set(keys)
        keys += [k for p in todo for k in [content_key(p, diag.identity, read_options)[1]] if k not in known]
    summary = consolidate(out, keys)
    summary.update(windows_per_s=tally.windows / seconds if seconds > 0 and tally.windows else None,
                   runs_per_s=tally.done / seconds if seconds > 0 and tally.done else None)
    return BatchResult(out, len(todo), tally.done, tally.skipped, tally.errors, seconds, interrupted, summary)
