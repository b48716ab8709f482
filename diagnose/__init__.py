"""jointdiag's model side: models, training, the diagnoser and its checkpoints, per-log diagnosis,
Rerun recordings, batch analysis, the benchmark and the command line. It uses ``replay``'s
public API only.

The names below are imported when first used (PEP 562), so ``import diagnose`` and the CLI's
``--help`` stay light; torch and rerun load with the first model or recording.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "Diagnoser": ".diagnoser", "ModelError": ".diagnoser", "UncalibratedWarning": ".diagnoser",
    "fit_on_windows": ".diagnoser", "load_windows": ".dataset", "LogSet": ".dataset", "TrainResult": ".diagnoser",
    "diagnose_log": ".diagnosis", "RunDiagnosis": ".diagnosis", "load_model": ".diagnosis",
    "replay_to_rerun": ".recording",
    "analyse_log": ".batch", "run_batch": ".batch", "BatchResult": ".batch",
    "Classifier": ".classifier", "TorchClassifier": ".classifier", "SVMClassifier": ".classifier",
    "make_classifier": ".classifier", "TrainConfig": ".train", "ArchConfig": ".models",
    "attach_maps": ".embeddings", "evaluate_predictions": ".metrics", "run_demo": ".demo",
    "MODEL_KINDS": ".kinds",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'diagnose' has no attribute {name!r}")
    value = getattr(importlib.import_module(_EXPORTS[name], __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return __all__
