"""The diagnoser: a classifier with its preprocessing, fitted from windows and kept in one file.

``fit_on_windows`` splits a window set, fits the preprocessing and a classifier on the training
part and measures it; :class:`Diagnoser` applies it to raw windows and saves it as a checkpoint,
``torch.save`` of plain dicts, strings and tensors only. It loads with ``torch.load(path, weights_only=True)`` (no arbitrary unpickling):

    {"format": "jointdiag-checkpoint", "format_version": 1,
     "meta": "<JSON: model kind, architecture, training settings, per-epoch history, class ids
              and names, input channels, sample rate, window and stride, normalisation,
              the training files' sha256, library versions, the t-SNE reference set's layout>",
     "tensors": {"net.<parameter>": ..., "svc.<attribute>": ..., "tsne.<view>": ...}}
"""

from __future__ import annotations

import json
import platform
import time
import warnings
from dataclasses import dataclass, field
from importlib.metadata import version
from pathlib import Path

import numpy as np
import torch

from replay import (DEFAULT_STRIDE, FAULTS, NORMAL_CLASS, ConfigError, JointDiagError, LogError, Resampled, WindowSet,
                    atomic_output, needed_signals, robot_signals, split)

from .classifier import Classifier, classifier_from_state, make_classifier
from .dataset import LogSet, load_windows
from .embeddings import network_features
from .envelope import windows_beyond
from .health import HEALTH_VIEW_ORDER, MIN_TAIL_WINDOWS, HealthModel, KnownFaults, health_view, verdicts
from .kinds import MODEL_KINDS
from .metrics import evaluate_predictions
from .models import ArchConfig
from .preprocess import Normalizer, Preprocessor, input_channels
from .train import TrainConfig

FORMAT = "jointdiag-checkpoint"
FORMAT_VERSION = 3  # 2: the whole-arm torque model, the health check and known-fault reach, calibration;
#                    3: the robot model (torque and tracking), models of fewer signals, the residual detector


class ModelError(JointDiagError):
    """A checkpoint cannot be used: missing, corrupt, another version, or other window parameters."""


class UncalibratedWarning(UserWarning):
    """A model trained on several arms is applied to logs without having been calibrated to their robot."""


def library_versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for dist in ("jointdiag", "torch", "numpy", "scikit-learn", "mcap", "rerun-sdk", "openTSNE"):
        try:
            out[dist] = version(dist)
        except Exception:  # noqa: BLE001 - an uninstalled optional library is just not listed
            pass
    return out


@dataclass
class Diagnoser:
    """A classifier with everything needed to apply it to new logs."""

    classifier: Classifier
    preprocess: Preprocessor  # raw windows -> network input (robot model residuals, standardisation)
    channels: tuple[str, ...]  # the raw channels the windows are cut from
    input_name: str  # "multi" | "fused"
    rate_hz: float
    window: int
    stride: int
    data: dict = field(default_factory=dict)  # training files and their hashes, split, seed
    metrics: dict = field(default_factory=dict)  # validation / test results at training time
    tsne: dict = field(default_factory=dict)  # view -> {"embedding", "reference", "labels", ...}: embeddings.py
    health: HealthModel | None = None  # normal or fault, for the robot it was fitted on (health.py)
    known: KnownFaults | None = None  # how far each known fault reaches; beyond: unknown fault
    calibration: dict = field(default_factory=dict)  # the robot it was calibrated to: logs, hashes, joints
    created: str = field(default_factory=lambda: time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
    versions: dict = field(default_factory=library_versions)

    @property
    def kind(self) -> str:
        return self.classifier.kind

    @property
    def identity(self) -> str:
        """A short stable id of the trained model (its training files, settings and creation time)."""
        import hashlib

        key = json.dumps([self.kind, self.data.get("hashes", []), self.channels, self.window, self.stride,
                          self.created], sort_keys=True)
        return f"{self.kind}-{hashlib.sha256(key.encode()).hexdigest()[:12]}"

    @property
    def uncalibrated(self) -> bool:
        """Trained on several arms and not calibrated: its normal part is every training arm's pooled, which
        is no robot's (README, the transfer benchmark: an unseen 1-joint arm's windows 73 % right so, 99 %
        calibrated)."""
        return self.data.get("arms", 1) > 1 and not self.calibration

    def warn_if_uncalibrated(self, path) -> None:
        """An :class:`UncalibratedWarning` where :attr:`uncalibrated` (the CLI prints it as one line)."""
        if self.uncalibrated:
            warnings.warn(f"{path} was trained on {self.data['arms']} arms and is not calibrated to a robot, so its "
                          f"verdicts are not to be trusted; calibrate it first: jointdiag calibrate {path} "
                          "NORMAL_LOGS... --out ROBOT.pt", UncalibratedWarning, stacklevel=2)

    @property
    def signals(self) -> list[str]:
        """The robot signals (``jointdiag train --signals``) a log must give this model."""
        return robot_signals(needed_signals(self.channels))

    @property
    def replay_stride(self) -> int:
        """The stride logs are diagnosed at: the paper's 29 samples, or the training stride when finer
        (a sparser training stride only thins out the training windows)."""
        return replay_stride(self.stride)

    def predict_proba(self, x_raw: np.ndarray) -> np.ndarray:
        """Class probabilities [N, 10] of windows [N, C, L] with the residual channels (not normalised)."""
        return self.classifier.predict_proba(self.preprocess(x_raw))

    def predict(self, x_raw: np.ndarray) -> np.ndarray:
        """Class index (0..9, ``replay.FAULTS[i]``) of windows [N, C, L] (see :meth:`predict_proba`)."""
        return self.predict_proba(x_raw).argmax(1)

    def assess(self, x_raw: np.ndarray, with_views: bool = False, groups: np.ndarray | None = None,
               joints: np.ndarray | None = None, source_steps=1):
        """(probabilities [N, 10], health score [N], verdict [N], views) of windows [N, C, L].

        The verdict is a class index, ``replay.UNKNOWN_CLASS`` for an unknown fault; views
        are every feature view (for the t-SNE maps) when ``with_views``, else {}. ``groups`` [N]
        names the windows of one arm at one time (its joints), for the fault's isolation; ``joints``
        [N] each window's joint (index in the log), to hold its reference against the calibration's
        motion (:mod:`envelope`); ``source_steps`` (one or [N]) the grid samples per sample of each window's
        log (``Resampled.source_step``), for the reading's noise.
        """
        x_in = self.preprocess(x_raw)
        proba, feats = network_features(self.classifier, x_in, views=None if with_views else HEALTH_VIEW_ORDER)
        if self.health is None:  # a model without a health check: the network's class alone
            return proba, np.full(len(proba), np.nan), proba.argmax(1), feats if with_views else {}
        score, verdict = verdicts(proba, health_view(feats), self.health, self.known, x_in, groups,
                                  self.preprocess.detectors(x_raw, source_steps), self.preprocess.frozen_scores(x_raw),
                                  self.preprocess.no_torque(x_raw),
                                  windows_beyond(self.calibration.get("envelope"), self.channels, x_raw, joints),
                                  self.preprocess.gain_share(x_raw), self.preprocess.offset_evidence(x_raw),
                                  lambda rows, classes: self.preprocess.actuator_misfit(x_raw[rows], classes))
        return proba, score, verdict, feats if with_views else {}

    def prepare(self, res: Resampled, path=None) -> Resampled:
        """A resampled log (at ``path``) as this model reads it: the command in the terms of the effort sensor
        (its robot model's actuator map, fitted with the rest of the normal behaviour; unchanged without one)."""
        try:
            return self.preprocess.prepare(res)
        except LogError as err:  # a signal the robot model needs: said with the log's name
            if err.path is not None or path is None:
                raise
            raise LogError(str(err), path) from None
        except ValueError as err:  # a log the model cannot read as it is: one line, as any model error
            raise ModelError(str(err), path) from None

    def extra_channels(self, res: Resampled) -> np.ndarray | None:
        """The channels this model computes on a prepared log (:meth:`prepare`) before windowing (its robot
        model's residuals)."""
        try:
            return self.preprocess.extra(res, self.window)
        except ValueError as err:  # a log the model cannot read as it is: one line, as any model error
            raise ModelError(str(err)) from None

    def read_logs(self, data, stride: int | None = None, labelled: bool = True, progress: bool = True,
                  **read_options) -> LogSet:
        """The logs of ``data`` as this model reads them: its channels, rate and window, every ``stride``
        samples (default: the replay stride). ``labelled=False``: a robot's own logs, taken as normal."""
        return load_windows(data, self.input_name, self.window, stride or self.replay_stride, rate_hz=self.rate_hz,
                            progress=progress, labelled=labelled, channels=self.channels, **read_options)

    def assess_windows(self, ws: WindowSet):
        """:meth:`assess` of a window set, the joints of each run at each time isolated together."""
        groups = np.unique(np.stack([ws.run.astype(np.float64), ws.end_s]), axis=1, return_inverse=True)[1]
        return self.assess(ws.x, groups=np.asarray(groups).reshape(-1), joints=ws.joint, source_steps=ws.source_steps)

    def windows(self, data: LogSet, outside: bool = False) -> WindowSet:
        """The labelled windows of ``data`` as this model reads them (with its own robot model); ``outside``: and
        those of faults outside the ten."""
        if data.channels != self.channels or data.length != self.window:
            raise ModelError(f"the model reads {self.input_name} windows of {self.window} samples; the data was "
                             f"loaded as {data.input_name} windows of {data.length}")
        if Preprocessor.uses_robot_model(self.channels) and self.preprocess.robot is None:
            raise ModelError("the model has no robot model of this robot (it was trained on arms of several "
                             "sizes); calibrate it on the robot's normal logs first (jointdiag calibrate)")
        return data.windows(lambda r: self.preprocess.robot, outside=outside)

    def check_windows(self, window: int | None = None, stride: int | None = None, path=None) -> None:
        for name, mine, asked in (("window", self.window, window), ("stride", self.stride, stride)):
            if asked is not None and asked != mine:
                raise ModelError(f"the model was trained on a {name} of {mine} samples, not {asked}; "
                                 f"use --{name} {mine} or retrain", path)

    def save(self, path: str | Path) -> None:
        config, tensors = self.classifier.state()
        tsne_meta = {}
        for view, d in self.tsne.items():
            tsne_meta[view] = {k: v for k, v in d.items() if not isinstance(v, np.ndarray)}
            for k, v in d.items():
                if isinstance(v, np.ndarray):
                    tensors[f"tsne.{view}.{k}"] = torch.from_numpy(np.ascontiguousarray(v))
        health_meta = None
        if self.health is not None:
            health_meta, arrays = self.health.state("health")
            tensors.update({k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in arrays.items()})
        if self.known is not None:
            _, arrays = self.known.state("known")
            tensors.update({k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in arrays.items()})
        meta = {"model": config, "classes": [{"id": f.id, "name": f.name} for f in FAULTS],
                "channels": list(self.channels), "signals": self.signals, "input": self.input_name, "rate_hz": self.rate_hz,
                "window": self.window, "stride": self.stride, "preprocess": self.preprocess.to_dict(),
                "data": self.data, "metrics": self.metrics, "tsne": tsne_meta, "health": health_meta,
                "calibration": self.calibration, "created": self.created, "versions": self.versions}
        path = Path(path)
        if path.parent and not path.parent.exists():
            path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_output(path) as f:
            torch.save({"format": FORMAT, "format_version": FORMAT_VERSION, "meta": json.dumps(meta),
                        "tensors": tensors}, f)

    @classmethod
    def load(cls, path: str | Path, precision: str | None = None) -> "Diagnoser":
        """The checkpoint at ``path``; ``precision`` ("fp32" / "bf16") replaces the one it was saved with."""
        path = Path(path)
        if not path.is_file():
            raise ModelError("no such model file", path)
        try:
            blob = torch.load(path, weights_only=True, map_location="cpu")
        except Exception as err:  # noqa: BLE001 - any unreadable file is reported the same way
            raise ModelError(f"not a readable jointdiag checkpoint ({type(err).__name__})", path) from None
        if not isinstance(blob, dict) or blob.get("format") != FORMAT:
            raise ModelError("not a jointdiag checkpoint", path)
        if blob.get("format_version") != FORMAT_VERSION:
            raise ModelError(f"checkpoint format {blob.get('format_version')} is from another version of "
                             f"jointdiag (this one reads format {FORMAT_VERSION}); retrain the model", path)
        try:
            meta, tensors = json.loads(blob["meta"]), blob["tensors"]
            classifier = classifier_from_state(meta["model"], tensors)
            if precision is not None:
                classifier.precision = precision
            tsne = {}
            for view, d in meta.get("tsne", {}).items():
                tsne[view] = dict(d)
                prefix = f"tsne.{view}."
                for k, v in tensors.items():
                    if k.startswith(prefix):
                        tsne[view][k[len(prefix):]] = v.numpy()
            arrays = {k: v.numpy() for k, v in tensors.items() if k.startswith(("health.", "known."))}
            health = HealthModel.from_state(meta["health"], arrays, "health") if meta.get("health") else None
            known = KnownFaults.from_state(arrays, "known") if "known.means" in arrays else None
            return cls(classifier, Preprocessor.from_dict(meta["preprocess"]), tuple(meta["channels"]),
                       meta["input"], float(meta["rate_hz"]), int(meta["window"]), int(meta["stride"]),
                       meta.get("data", {}), meta.get("metrics", {}), tsne, health, known,
                       meta.get("calibration", {}), meta.get("created", ""), meta.get("versions", {}))
        except (KeyError, TypeError, ValueError, RuntimeError) as err:
            raise ModelError(f"checkpoint is damaged ({type(err).__name__}: {err})", path) from None


@dataclass
class TrainResult:
    diagnoser: Diagnoser
    windows: WindowSet  # every window, with each arm's residuals (not normalised)
    network_input: np.ndarray  # the same windows as the network saw them (each arm's normalisation)
    train_idx: np.ndarray
    val_idx: np.ndarray
    test_idx: np.ndarray
    seconds: float

    def attach_maps(self, seed: int = 0) -> None:
        """The t-SNE reference maps, from the training windows."""
        from .embeddings import attach_maps

        attach_maps(self.diagnoser, self.network_input[self.train_idx], self.windows.y[self.train_idx], seed=seed)


def _normal_parts(data: LogSet, ws_raw: WindowSet, train: np.ndarray):
    """Each arm's robot model (from its normal training runs), the windows with their residuals,
    the network input (each arm's normalisation) and the default normal part (all arms pooled)."""
    uses_robot = Preprocessor.uses_robot_model(data.channels)
    train_runs = np.unique(ws_raw.run[train])
    robots = {a: data.fit_robot(np.intersect1d(data.runs_of(a), train_runs)) for a in data.arms} if uses_robot else {}
    ws = data.windows(lambda r: robots.get(data.arm[r]), keep_straddling=True)  # as fit_on_windows' ws_raw
    channels = input_channels(data.channels)
    x_net = ws.x[:, :len(channels)]  # the health check's own channels are no network input
    pooled = Normalizer.fit(x_net[train], ws.y[train])  # what carries the class: every arm's statistics
    x_in = np.empty_like(x_net)
    arm_of = ws.run_arm[ws.run]
    # Each arm's scale from its normal *runs*, as calibration sees a robot: the healthy joints of a faulty
    # run feel the fault through the coupling, and would widen the scale the network learns on.
    normal_run = data.run_class[ws.run] == NORMAL_CLASS
    for k, a in enumerate(ws.arms):
        mine = arm_of == k
        on_arm = train[(mine & normal_run)[train]]
        norm = pooled.with_robot(Normalizer.fit(x_net[on_arm]), channels) if len(on_arm) else pooled
        x_in[mine] = norm(x_net[mine])
    if len(data.arms) == 1:  # one robot: its normal part is the model's
        default_robot = robots.get(data.arms[0])
        default_norm = pooled
    else:  # many: the model's own normal part is of all of them pooled (calibration replaces it)
        joints = {len(data.logs[r].names) for r in train_runs}
        default_robot = data.fit_robot(train_runs) if uses_robot and len(joints) == 1 else None
        normal_train = data.normal_runs(train_runs)
        if default_robot is not None:
            wp = data.windows(lambda r: default_robot, runs=normal_train)
            default_norm = pooled.with_robot(Normalizer.fit(wp.x[:, :len(channels)], wp.y), channels)
        else:
            default_norm = pooled
    return ws, x_in, Preprocessor(data.channels, default_robot, default_norm)


def replay_stride(train_stride: int) -> int:
    return min(train_stride, DEFAULT_STRIDE)


def _as_shipped(data: LogSet, pre: Preprocessor, ws: WindowSet, train: np.ndarray,
                val: np.ndarray) -> tuple[WindowSet, WindowSet] | None:
    """Raw windows of the training and of the validation part's normal runs as the model's own normal part reads
    them (``pre``: a model of several arms, all of them pooled), or None where the validation part's give fewer
    than ``MIN_TAIL_WINDOWS`` a joint, too few to set a threshold on (a small training set, as the quick bench's)."""
    runs = [data.normal_runs(np.unique(ws.run[idx])) for idx in (train, val)]
    if not all(len(r) for r in runs):
        return None
    held = data.windows(lambda r: pre.robot, runs=runs[1])
    if len(held) < MIN_TAIL_WINDOWS * pre.robot.joints:
        return None
    return data.windows(lambda r: pre.robot, runs=runs[0]), held


def fit_health(clf, x_in: np.ndarray, y: np.ndarray, train: np.ndarray, val: np.ndarray, rate_hz: float,
               stride: int, pre: Preprocessor, raw: WindowSet,
               shipped: tuple[WindowSet, WindowSet] | None = None) -> tuple[HealthModel | None, KnownFaults | None]:
    """The health check on the training arms' normal windows (thresholds on the validation ones; ``raw``: every
    window with its raw channels, for the detectors) and the reach of every known fault, in the network's last
    feature view. ``shipped`` (:func:`_as_shipped`): the normal runs' windows as the model's own normal part reads
    them, which the health check is fitted on instead (a model of several arms judges another arm through its
    pooled normal part until it is calibrated, and calibration fits a health check of its own)."""
    normal_tr, normal_va = train[y[train] == NORMAL_CLASS], val[y[val] == NORMAL_CLASS]
    if not len(normal_tr) or not len(normal_va):
        return None, None
    def view(x):
        return health_view(network_features(clf, x)[1])
    if shipped is None:
        fit_in, held_in, held_raw = x_in[normal_tr], x_in[normal_va], raw.subset(normal_va)
    else:
        fit_in, held_in, held_raw = pre(shipped[0].x), pre(shipped[1].x), shipped[1]
    health = HealthModel.fit(view(fit_in), view(held_in), rate_hz, replay_stride(stride),
                             x_held_out=held_in, residual_channels=pre.residual_indices,
                             detectors_held_out=pre.detectors(held_raw.x, held_raw.source_steps),
                             misfit_held_out=pre.actuator_misfit(held_raw.x, NORMAL_CLASS))
    tr = train[np.random.default_rng(0).permutation(len(train))[:4000]]
    known = KnownFaults.fit(view(x_in[tr]), y[tr], view(x_in[val]), y[val])
    return health, known


def fit_on_windows(data: LogSet, kind: str, input_name: str | None = None, split_how: str = "run",
                   train_cfg: TrainConfig | None = None, arch: ArchConfig | None = None, progress: bool = True,
                   desc: str | None = None) -> TrainResult:
    """Split ``data``, fit each arm's normal part and a ``kind`` model on the training part, and measure it."""
    if kind not in MODEL_KINDS:
        raise ConfigError(f"unknown model {kind!r}; use one of {', '.join(MODEL_KINDS)}")
    train_cfg = train_cfg or TrainConfig()
    # Windows across a fault's onset are trained and validated on, as the class at their last sample (the joint's
    # state when the verdict is given): a model trained on mid-run onsets (simulate --onset random) then names a
    # fault before its window has filled with it, and the known faults' reach, fitted on the validation windows,
    # takes such windows in instead of calling them unknown. The accuracy figures leave them out, as `evaluate`
    # does. Whole-run faults have none. (README, The simulator: the detection delay on development arms.)
    ws_raw = data.windows(lambda r: None, keep_straddling=True)  # the split is decided on the windows themselves
    present = np.unique(ws_raw.y)
    if len(present) < 2:
        only = FAULTS[int(present[0])].label if len(present) else "none"
        raise ConfigError(f"the data holds windows of one class only ({only}); a classifier needs at least two")
    tr, va, te = split(ws_raw, split_how, seed=train_cfg.seed)
    if not len(tr) or not len(va):
        raise ConfigError(f"too few runs to split by {split_how}: {len(tr)} training and {len(va)} validation "
                          "windows; simulate more runs per fault")
    ws, x_in, pre = _normal_parts(data, ws_raw, tr)
    arch = arch or ArchConfig(kind=kind)
    arch.kind, arch.in_channels, arch.length = kind, len(pre.input_channels), ws.length
    clf = make_classifier(kind, arch, train_cfg)
    t0 = time.perf_counter()
    clf.fit(x_in[tr], ws.y[tr], x_in[va], ws.y[va], progress=progress, desc=desc)
    seconds = time.perf_counter() - t0
    shipped = _as_shipped(data, pre, ws, tr, va) if len(data.arms) > 1 and pre.robot is not None else None
    health, known = fit_health(clf, x_in, ws.y, tr, va, ws.rate_hz, ws.stride, pre, ws, shipped)
    metrics = {"train_seconds": seconds}
    for name, idx in (("train", tr), ("val", va), ("test", te)):
        idx = idx[~ws.straddle[idx]]
        if len(idx):
            m = evaluate_predictions(ws.y[idx], clf.predict_proba(x_in[idx]))
            metrics[name] = {"accuracy": m["accuracy"], "windows": m["windows"]}
    train_runs = sorted(set(ws.run[tr].tolist()))
    info = {"files": [Path(ws.files[r]).name for r in train_runs], "hashes": [ws.hashes[r] for r in train_runs],
            "split": split_how, "seed": train_cfg.seed, "arms": len(data.arms),
            "windows": {"train": len(tr), "val": len(va), "test": len(te)}}
    diag = Diagnoser(clf, pre, data.channels, input_name or data.input_name, ws.rate_hz, ws.length, ws.stride,
                     info, metrics, health=health, known=known)
    return TrainResult(diag, ws, x_in, tr, va, te, seconds)
