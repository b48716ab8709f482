"""``jointdiag batch``: diagnose many logs into Parquet tables, resumable, on a process pool or Ray.

Underneath is one plain function per log, :func:`analyse_log` (read -> windows -> diagnose ->
rows), which imports no scheduling framework; the engines only decide where it runs.

Each finished log leaves ``DIR/parts/<key>.windows.parquet`` then ``<key>.run.parquet``
(written atomically, the run file last), keyed by the log's content hash and the model's
identity. A batch that is interrupted (Ctrl-C, a killed worker) keeps them, and the same
command run again processes only the logs without a part. ``DIR/runs.parquet`` and
``DIR/windows.parquet`` are rebuilt from the parts at the end, streaming, so memory does
not grow with the number of logs.
"""

from __future__ import annotations

import hashlib
import os
import time
import traceback
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl

from replay import FAULT_IDS, FAULTS, JointDiagError
from replay.dataset import file_hash, find_logs
from replay.mcap_write import atomic_path

from .checkpoint import Diagnoser

PARTS = "parts"
PROB_COLUMNS = [f"p_{f}" for f in FAULT_IDS]
WINDOW_SCHEMA = {"run_id": pl.String, "file": pl.String, "joint": pl.String, "start_s": pl.Float64,
                 "end_s": pl.Float64, "class_id": pl.String, "class_name": pl.String, "confidence": pl.Float64,
                 **{c: pl.Float64 for c in PROB_COLUMNS}, "truth_id": pl.String}
RUN_SCHEMA = {"run_id": pl.String, "file": pl.String, "content_hash": pl.String, "status": pl.String,
              "message": pl.String, "duration_s": pl.Float64, "joints": pl.List(pl.String), "windows": pl.Int64,
              "verdict": pl.String, "fault_joint": pl.String, "verdicts": pl.List(pl.String),
              "first_fault_s": pl.List(pl.Float64), "first_detection_s": pl.Float64, "truth": pl.String,
              "truth_joint": pl.String, "onset_s": pl.Float64, "detection_delay_s": pl.Float64,
              "window_accuracy": pl.Float64, "model_id": pl.String, "processing_s": pl.Float64}


def part_key(content_hash: str, model_id: str) -> str:
    return f"{content_hash[:20]}-{model_id}"


def analyse_log(path: str | Path, diag: Diagnoser, content_hash: str, rrd_dir: str | Path | None = None) -> tuple[dict, dict]:
    """One log -> (its run row, its window columns). Bad logs give an ``error`` row, never raise."""
    path = Path(path)
    t0 = time.perf_counter()
    run = {k: None for k in RUN_SCHEMA}
    run.update(run_id=path.stem, file=str(path), content_hash=content_hash, model_id=diag.identity, windows=0)
    windows = {k: [] for k in WINDOW_SCHEMA}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a cut-off log's note would go nowhere useful from a worker
            if rrd_dir is not None:
                from .recording import replay_to_rerun

                result, _, _ = replay_to_rerun(path, diag, save=Path(rrd_dir) / f"{path.stem}.rrd")
            else:
                from .replay_run import diagnose_log

                result = diagnose_log(path, diag)
        _fill(run, windows, result)
        run["status"] = "ok"
    except JointDiagError as err:
        run.update(status="error", message=str(err))
    except Exception as err:  # noqa: BLE001 - one broken log must not end the batch
        where = traceback.extract_tb(err.__traceback__)[-1]
        run.update(status="error", message=f"{path}: {type(err).__name__}: {err} ({Path(where.filename).name}:{where.lineno})")
    run["processing_s"] = time.perf_counter() - t0
    return run, windows


def _fill(run: dict, windows: dict, result) -> None:
    summary = result.summary()
    per_joint = summary["per_joint"]
    run.update(run_id=result.run_id, duration_s=result.duration_s, joints=result.joints, windows=summary["windows"],
               verdicts=[r["verdict"] for r in per_joint], first_fault_s=[r["first_fault_s"] for r in per_joint],
               window_accuracy=summary["accuracy"])
    faulty = [r for r in per_joint if r["verdict"] != "F10"]
    run["verdict"], run["fault_joint"] = (faulty[0]["verdict"], faulty[0]["joint"]) if faulty else ("F10", None)
    firsts = [r["first_fault_s"] for r in per_joint if r["first_fault_s"] is not None]
    run["first_detection_s"] = min(firsts) if firsts else None
    true_faulty = [r for r in per_joint if r["truth"] not in (None, "F10")]
    if true_faulty:
        t = true_faulty[0]
        run.update(truth=t["truth"], truth_joint=t["joint"], onset_s=t["onset_s"], detection_delay_s=t["detection_delay_s"])
    elif all(r["truth"] == "F10" for r in per_joint):
        run["truth"] = "F10"
    w, j = result.proba.shape[:2]
    cls = result.predicted
    windows["run_id"] = [result.run_id] * (w * j)
    windows["file"] = [str(result.path)] * (w * j)
    windows["joint"] = result.joints * w
    windows["start_s"] = np.repeat(result.start_s, j).tolist()
    windows["end_s"] = np.repeat(result.end_s, j).tolist()
    flat = cls.reshape(-1)
    windows["class_id"] = [FAULT_IDS[c] for c in flat]
    windows["class_name"] = [FAULTS[c].name for c in flat]
    p = result.proba.reshape(w * j, -1)
    windows["confidence"] = p.max(1).tolist()
    for k, c in enumerate(PROB_COLUMNS):
        windows[c] = p[:, k].tolist()
    truth = result.truth.reshape(-1)
    windows["truth_id"] = [FAULT_IDS[t] if t >= 0 else None for t in truth]


def write_part(parts: Path, key: str, run: dict, windows: dict) -> None:
    with atomic_path(parts / f"{key}.windows.parquet") as tmp:
        pl.DataFrame(windows, schema=WINDOW_SCHEMA).write_parquet(tmp)
    with atomic_path(parts / f"{key}.run.parquet") as tmp:  # last: its presence marks the log done
        pl.DataFrame([run], schema=RUN_SCHEMA).write_parquet(tmp)


# -- engines ---------------------------------------------------------------------------------
_WORKER: dict = {}


def _init_worker(model_path: str, threads: int) -> None:
    import torch

    torch.set_num_threads(threads)
    _WORKER["diag"] = Diagnoser.load(model_path)


def content_key(path: str, model_id: str) -> tuple[str, str]:
    """(content sha256, part key) of a log; an unreadable file gets a key from its path."""
    try:
        h = file_hash(Path(path))
    except OSError:  # analyse_log reports why in the log's error row
        h = "unreadable-" + hashlib.sha256(path.encode()).hexdigest()
    return h, part_key(h, model_id)


def process_one(path: str, diag: Diagnoser, parts: Path, rrd_dir: str | None) -> dict:
    """Hash one log, skip it when its part (and recording) exist, else analyse it and write its part."""
    h, key = content_key(path, diag.identity)
    if (parts / f"{key}.run.parquet").exists() and not (rrd_dir and not _rrd_exists(rrd_dir, path)):
        return {"key": key, "status": "skipped", "windows": 0}
    run, windows = analyse_log(path, diag, h, rrd_dir)
    write_part(parts, key, run, windows)
    return {"key": key, "status": run["status"], "windows": run["windows"]}


def _work(path: str, parts: str, rrd_dir: str | None) -> dict:
    return process_one(path, _WORKER["diag"], Path(parts), rrd_dir)


def run_local(todo: list[str], model_path: str, parts: Path, rrd_dir: str | None, workers: int, on_done) -> None:
    """A process pool, the model loaded once per worker; hashing is done in the workers too."""
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    threads = max(1, (os.cpu_count() or 1) // workers)
    if workers == 1:  # no pool to pay for
        _init_worker(model_path, threads)
        for path in todo:
            on_done(_work(path, str(parts), rrd_dir))
        return
    with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=_init_worker,
                             initargs=(model_path, threads)) as pool:
        pending, queue = set(), list(todo)
        try:
            while queue or pending:
                while queue and len(pending) < 2 * workers:  # a bounded queue: memory stays flat
                    pending.add(pool.submit(_work, queue.pop(0), str(parts), rrd_dir))
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    on_done(f.result())
        except BaseException:
            for f in pending:
                f.cancel()
            pool.shutdown(wait=False, cancel_futures=True)
            raise


def run_ray(todo, model_path: str, parts: Path, rrd_dir: str | None, workers: int, on_done, address: str | None) -> None:
    """Ray Data: decoding in tasks, the model held in actors, results written as they come."""
    try:
        import ray
    except ImportError:
        raise JointDiagError("the ray engine needs the extra: pip install 'jointdiag[ray]'") from None
    from .ray_engine import run_with_ray

    run_with_ray(ray, todo, model_path, str(parts), rrd_dir, workers, on_done, address)


# -- the batch -------------------------------------------------------------------------------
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


def run_batch(inputs, model_path: str | Path, out: str | Path, *, rrd: bool = False, workers: int = 1,
              engine: str = "local", ray_address: str | None = None, progress: bool = True) -> BatchResult:
    from tqdm import tqdm

    from replay.dataset_sim import prepare_out_dir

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
    counts = {"done": 0, "errors": 0, "windows": 0, "skipped": 0}
    keys: list[str] = []
    t0 = time.perf_counter()
    bar = tqdm(total=len(todo), desc="batch", unit="log", disable=not progress or None, leave=False)

    def on_done(r: dict) -> None:
        keys.append(r["key"])
        if r["status"] == "skipped":
            counts["skipped"] += 1
            bar.update()
            return
        counts["done"] += 1
        counts["errors"] += r["status"] != "ok"
        counts["windows"] += r["windows"] or 0
        el = time.perf_counter() - t0
        bar.set_postfix(errors=counts["errors"], rate=f"{counts['done'] / max(el, 1e-9):.1f} log/s")
        bar.update()

    interrupted = None
    try:
        if todo:
            if engine == "ray":
                run_ray(todo, str(model_path), parts, rrd_dir, workers, on_done, ray_address)
            elif engine == "local":
                run_local(todo, str(model_path), parts, rrd_dir, workers, on_done)
            else:
                raise JointDiagError(f"unknown engine {engine!r}; use local or ray")
    except KeyboardInterrupt:
        interrupted = "interrupted"
    except Exception as err:  # noqa: BLE001 - e.g. BrokenProcessPool: a worker was killed
        from concurrent.futures.process import BrokenProcessPool

        if not isinstance(err, BrokenProcessPool):
            raise
        interrupted = "a worker died"
    finally:
        bar.close()
    seconds = time.perf_counter() - t0
    if interrupted:  # logs never reached still have their finished parts from earlier runs
        known = set(keys)
        keys += [k for p in todo for k in [content_key(p, diag.identity)[1]] if k not in known]
    summary = consolidate(out, keys)
    summary.update(windows_per_s=counts["windows"] / seconds if seconds > 0 and counts["windows"] else None,
                   runs_per_s=counts["done"] / seconds if seconds > 0 and counts["done"] else None)
    return BatchResult(out, len(todo), counts["done"], counts["skipped"], counts["errors"], seconds, interrupted,
                       summary)


def _rrd_exists(rrd_dir: str, path: str) -> bool:
    return (Path(rrd_dir) / f"{Path(path).stem}.rrd").exists()


def consolidate(out: Path, keys: list[str]) -> dict:
    """Rebuild runs.parquet and windows.parquet from the parts of ``keys`` (streaming) and summarise."""
    parts = out / PARTS
    keys = list(dict.fromkeys(keys))  # the same content twice is one run
    run_files = [parts / f"{k}.run.parquet" for k in keys if (parts / f"{k}.run.parquet").exists()]
    win_files = [parts / f"{k}.windows.parquet" for k in keys if (parts / f"{k}.run.parquet").exists()]
    with atomic_path(out / "runs.parquet") as tmp:
        (pl.scan_parquet(run_files) if run_files else pl.LazyFrame(schema=RUN_SCHEMA)).sink_parquet(tmp)
    with atomic_path(out / "windows.parquet") as tmp:
        (pl.scan_parquet(win_files) if win_files else pl.LazyFrame(schema=WINDOW_SCHEMA)).sink_parquet(tmp)
    return summarise(pl.read_parquet(out / "runs.parquet"), out / "windows.parquet")


def summarise(runs: pl.DataFrame, windows_path: Path) -> dict:
    ok = runs.filter(pl.col("status") == "ok")
    verdicts = {r["verdict"]: r["len"] for r in ok.group_by("verdict").len().sort("verdict").iter_rows(named=True)}
    out = {"runs": runs.height, "ok": ok.height, "errors": runs.height - ok.height,
           "verdicts": {f"{fid} {FAULTS[FAULT_IDS.index(fid)].name}": n for fid, n in
                        sorted(verdicts.items(), key=lambda kv: FAULT_IDS.index(kv[0]))},
           "error_messages": runs.filter(pl.col("status") != "ok")["message"].to_list()[:20]}
    labelled = ok.filter(pl.col("truth").is_not_null())
    if labelled.height:
        cm = np.zeros((10, 10), int)
        for t, v in labelled.select("truth", "verdict").iter_rows():
            cm[FAULT_IDS.index(t), FAULT_IDS.index(v)] += 1
        win = pl.scan_parquet(windows_path).filter(pl.col("truth_id").is_not_null()).select(
            (pl.col("class_id") == pl.col("truth_id")).mean().alias("acc"), pl.len().alias("n")).collect()
        delays = labelled["detection_delay_s"].drop_nulls()
        out.update(run_accuracy=float(np.trace(cm) / cm.sum()), confusion=cm.tolist(), classes=list(FAULT_IDS),
                   window_accuracy=float(win["acc"][0]) if win["n"][0] else None,
                   mean_detection_delay_s=float(delays.mean()) if len(delays) else None,
                   detected_runs=len(delays),
                   missed_faults=int(labelled.filter((pl.col("truth") != "F10") & pl.col("detection_delay_s").is_null()).height))
    return out
