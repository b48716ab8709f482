"""The one thread-count rule: how many torch threads a process gets."""

from __future__ import annotations

import os


def cores() -> int:
    """The cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def omp_threads() -> int:
    """OMP_NUM_THREADS when set to a whole number >= 1 (the limit torch and OpenMP read), else 0."""
    value = os.environ.get("OMP_NUM_THREADS", "").strip()
    return int(value) if value.isdigit() and int(value) >= 1 else 0


def threads_per_worker(workers: int = 1, requested: int = 0) -> int:
    """``requested`` threads if given, else OMP_NUM_THREADS if set, else the cores shared out between ``workers``
    processes (at least 1)."""
    return requested or omp_threads() or max(1, cores() // max(1, workers))


# A batch worker runs torch on one thread, and a batch uses more cores through more workers. Its
# forward passes are one log's windows at a time (~50 for a 40-s log): measured here, a second
# thread made them 1.5x faster on an idle machine, equal at 4 windows (a 5-s log), and up to 80x
# slower while other work kept the cores busy (OpenMP threads spin, waiting for a descheduled peer;
# OMP_WAIT_POLICY=PASSIVE instead halved 2-thread inference on the idle machine).
BATCH_WORKER_THREADS = 1


def set_torch_threads(workers: int = 1, requested: int = 0) -> None:
    import torch

    torch.set_num_threads(threads_per_worker(workers, requested))
