"""Simulate a folder of run logs: the engine behind ``jointdiag simulate``."""

from __future__ import annotations

import re
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..errors import ConfigError
from ..faults import NORMAL, Fault
from ..files import prepare_out_dir
from .arms import DrawnArm, draw_arms
from .runlog import write_run_log
from .simulate import RunSpec, SimulationConfig, check_specs, run_seed, simulate_runs

BATCH_RUNS = 128  # runs simulated together: bounds memory (~40 MB a batch at the defaults; up to twice that
# where runs start their fault mid-run, each simulated beside its healthy twin)
RANDOM_JOINT = "random"  # fault_joint: each run's faulty joint drawn from its seed
RANDOM_ONSET = "random"  # onset_s: each fault run's onset drawn from its seed, within ONSET_SPAN of the run
ONSET_SPAN = (0.25, 0.75)  # of a run's duration: windows of normal operation before the onset, of the fault after
_JOINT_STREAM = 0x4A4F494E54  # "JOINT": the faulty joint's own random stream, apart from the run's signals
_ONSET_STREAM = 0x4F4E534554  # "ONSET": the onset's own stream
_NAME = re.compile(r"^(F\d+|custom)-.*-(\d{4,})\.mcap$")


@dataclass
class SimulationSummary:
    out_dir: Path
    files: list[Path]
    existing: int
    seconds: float
    samples: int
    arms: list[str]  # ids of the drawn arms simulated; empty for the default arm


def next_indices(out_dir: Path) -> dict[str, int]:
    """For each fault id, the first run number not yet used by a log in ``out_dir``."""
    nxt: dict[str, int] = {}
    for path in out_dir.glob("*.mcap"):
        m = _NAME.match(path.name)
        if m:
            nxt[m.group(1)] = max(nxt.get(m.group(1), 0), int(m.group(2)) + 1)
    return nxt


def random_fault_joint(seed: int, joints: int) -> int:
    """The faulty joint of a run with ``fault_joint="random"``, drawn from the run's seed (0-based)."""
    return int(np.random.default_rng([_JOINT_STREAM, int(seed)]).integers(joints))


def random_onset(seed: int, duration_s: float) -> float:
    """The onset (s) of a fault run with ``onset_s="random"``, drawn from the run's seed within ONSET_SPAN."""
    lo, hi = ONSET_SPAN
    return round(float(np.random.default_rng([_ONSET_STREAM, int(seed)]).uniform(lo, hi)) * duration_s, 3)


def simulate_folder(out_dir: str | Path, faults: list[Fault], runs_per_fault: int, config: SimulationConfig,
                    onset_s: float | str = 0.0, fault_joint: int | str = 0, seed: int = 0, progress: bool = True,
                    arms: int | list[DrawnArm] | None = None, normal_runs: int = 0) -> SimulationSummary:
    """Simulate ``runs_per_fault`` runs of every fault and write one ``.mcap`` each into ``out_dir``.

    ``arms``: None simulates ``config`` (its arm); K draws K arms (``draw_arms(K, config.joints,
    seed)``); a list of drawn arms uses those. Run n of each fault (its number in the folder) goes
    to arm n mod K, on ``config``'s duration, rate and noise; on top, every arm gets ``normal_runs`` more normal
    (F10) runs. ``fault_joint``: a 0-based joint, or ``"random"`` to draw it from each run's seed.
    ``onset_s``: when the faults start (0: the whole run), or ``"random"``: each fault run's own onset,
    drawn from its seed within ONSET_SPAN of the run (runs to train a model that names a fault soon
    after it starts: the windows across an onset are training windows too).

    A folder that already holds logs is added to: new runs are numbered after the existing
    ones of the same fault (and seeded by that number), so nothing is overwritten.
    """
    if runs_per_fault < 1:
        raise ConfigError(f"runs per fault must be >= 1, got {runs_per_fault}")
    if isinstance(onset_s, str) and onset_s != RANDOM_ONSET:
        raise ConfigError(f"onset must be a time in s or {RANDOM_ONSET!r}, got {onset_s!r}")
    if int(normal_runs) != normal_runs or normal_runs < 0:
        raise ConfigError(f"normal runs per arm must be an integer >= 0, got {normal_runs}")
    if isinstance(arms, int):
        arms = draw_arms(arms, config.joints, seed)
    if arms is not None and not arms:
        raise ConfigError("no arms to simulate")
    configs = [config] if arms is None else [arm.config(config) for arm in arms]
    joints = min(c.joints for c in configs)
    if fault_joint != RANDOM_JOINT and not (isinstance(fault_joint, int) and 0 <= fault_joint < joints):
        raise ConfigError(f"fault joint {fault_joint!r} is not one of the {joints} joints (nor {RANDOM_JOINT!r})")
    counts = {f: runs_per_fault for f in faults}
    if normal_runs:
        counts[NORMAL] = counts.get(NORMAL, 0) + normal_runs * len(configs)
    out = Path(out_dir)
    start = next_indices(out) if out.is_dir() else {}
    groups: list[list[RunSpec]] = [[] for _ in configs]  # the runs of each arm, simulated together
    for f, count in counts.items():
        for i in range(count):
            index = start.get(f.id, 0) + i
            arm = index % len(configs)  # by the run's number: runs added to a folder go on to the next arms
            s = run_seed(seed, f.id, index)
            joint = random_fault_joint(s, configs[arm].joints) if fault_joint == RANDOM_JOINT else fault_joint
            onset = onset_s
            if onset_s == RANDOM_ONSET:  # a normal run has no onset
                onset = 0.0 if f == NORMAL else random_onset(s, config.duration_s)
            groups[arm].append(RunSpec(fault=f, fault_joint=joint, onset_s=onset, seed=s, index=index))
    for arm_config, specs in zip(configs, groups):
        check_specs(arm_config, specs)  # before the folder: a refusal leaves none behind
    out = prepare_out_dir(out)
    existing = sum(1 for p in out.glob("*.mcap"))
    t0 = time.perf_counter()
    files: list[Path] = []
    with tqdm(total=sum(map(len, groups)), desc="simulate", unit="run", disable=not progress or None,
              leave=False) as bar:
        for arm_config, specs in zip(configs, groups):
            for b0 in range(0, len(specs), BATCH_RUNS):
                runs = simulate_runs(arm_config, specs[b0:b0 + BATCH_RUNS])
                for b, spec in enumerate(runs.specs):
                    path = out / f"{spec.run_id}.mcap"
                    write_run_log(path, runs, b)
                    files.append(path)
                    bar.update()
    return SimulationSummary(out, files, existing, time.perf_counter() - t0, len(files) * config.samples,
                             [c.arm_id for c in configs if c.arm_id])
