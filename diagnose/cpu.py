"""The one thread-count rule: how many torch threads a process gets."""

from __future__ import annotations

import os


def cores() -> int:
    """The cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def threads_per_worker(workers: int = 1, requested: int = 0) -> int:
    """``requested`` threads if given, else the cores shared out between ``workers`` processes (at least 1)."""
    return requested or max(1, cores() // max(1, workers))


def set_torch_threads(workers: int = 1, requested: int = 0) -> None:
    import torch

    torch.set_num_threads(threads_per_worker(workers, requested))
