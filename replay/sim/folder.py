"""Simulate a folder of run logs: the engine behind ``jointdiag simulate``."""

from __future__ import annotations

import re
import time
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from ..errors import ConfigError
from ..faults import Fault
from ..files import prepare_out_dir
from .runlog import write_run_log
from .simulate import RunSpec, SimulationConfig, run_seed, simulate_runs

BATCH_RUNS = 128  # runs simulated together: bounds memory (~40 MB a batch at the defaults)
_NAME = re.compile(r"^(F\d+|custom)-.*-(\d{4,})\.mcap$")


@dataclass
class SimulationSummary:
    out_dir: Path
    files: list[Path]
    existing: int
    seconds: float
    samples: int


def next_indices(out_dir: Path) -> dict[str, int]:
    """For each fault id, the first run number not yet used by a log in ``out_dir``."""
    nxt: dict[str, int] = {}
    for path in out_dir.glob("*.mcap"):
        m = _NAME.match(path.name)
        if m:
            nxt[m.group(1)] = max(nxt.get(m.group(1), 0), int(m.group(2)) + 1)
    return nxt


def simulate_folder(out_dir: str | Path, faults: list[Fault], runs_per_fault: int, config: SimulationConfig,
                    onset_s: float = 0.0, fault_joint: int = 0, seed: int = 0,
                    progress: bool = True) -> SimulationSummary:
    """Simulate ``runs_per_fault`` runs of every fault and write one ``.mcap`` each into ``out_dir``.

    A folder that already holds logs is added to: new runs are numbered after the existing
    ones of the same fault (and seeded by that number), so nothing is overwritten.
    """
    if runs_per_fault < 1:
        raise ConfigError(f"runs per fault must be >= 1, got {runs_per_fault}")
    out = prepare_out_dir(out_dir)
    start = next_indices(out)
    specs = [RunSpec(fault=f, fault_joint=fault_joint, onset_s=onset_s,
                     seed=run_seed(seed, f.id, start.get(f.id, 0) + i), index=start.get(f.id, 0) + i)
             for f in faults for i in range(runs_per_fault)]
    existing = sum(1 for p in out.glob("*.mcap"))
    t0 = time.perf_counter()
    files: list[Path] = []
    with tqdm(total=len(specs), desc="simulate", unit="run", disable=not progress or None, leave=False) as bar:
        for b0 in range(0, len(specs), BATCH_RUNS):
            runs = simulate_runs(config, specs[b0:b0 + BATCH_RUNS])
            for b, spec in enumerate(runs.specs):
                path = out / f"{spec.run_id}.mcap"
                write_run_log(path, runs, b)
                files.append(path)
                bar.update()
    return SimulationSummary(out, files, existing, time.perf_counter() - t0, len(files) * config.samples)
