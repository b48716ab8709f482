"""``jointdiag bench``: the paper's comparison (Tables 3 and 4) reproduced on our simulated data.

``trials`` trains and measures (journalled, resumable); ``report`` writes ``bench.md`` (the
tables), one CSV per table, ``curves.png`` (validation accuracy per epoch, as the paper's
Fig. 5), ``snr.png`` (accuracy against SNR) and ``bench.json`` (every number).
"""

from __future__ import annotations

from pathlib import Path

from .report import write_report
from .trials import QUICK, BenchPlan, Trials


def run_bench(out: str | Path, quick: bool = False, progress: bool = True, report: bool = False) -> Path:
    trials = Trials(Path(out), QUICK if quick else BenchPlan(), progress)
    trials.report_only() if report else trials.run()
    return write_report(trials.out, trials.plan, trials.results)
