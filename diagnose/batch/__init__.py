"""Batch analysis of many logs: ``analyse`` one log, ``engines`` that run it, ``parts`` and tables, ``run``."""

from .analyse import analyse_log
from .run import BatchResult, run_batch

__all__ = ["analyse_log", "run_batch", "BatchResult"]
