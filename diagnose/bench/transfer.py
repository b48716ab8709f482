"""``jointdiag bench --transfer``: a model for any arm, calibrated to arms it never saw.

For each number of joints: simulate a training set on randomised arms (the fault on a random
joint, every arm with its own normal runs), train a ResNet whose normal part is fitted per arm;
then draw target arms inside the ranges and outside them (up to 1.5x beyond), never trained on
(their own seeds), and for each: 10 normal runs to calibrate on, and test runs of every fault on
a random joint. The model is measured on the test runs twice: as it is (its pooled normal part)
and calibrated to the target. Normal runs of 120 s give the false alarms; faults outside the
ten (gains of 0.5, noise bursts on the position sensor, an actuator dead zone) give "fault" and
"unknown" rates; runs with a mid-run onset give the detection delay.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from replay import FAULTS, NORMAL, SimulationConfig, custom_fault, draw_arms, simulate_folder

from ..calibrate import calibrate, load_calibration
from ..dataset import load_windows
from ..diagnoser import Diagnoser, fit_on_windows
from ..diagnosis import SMOOTH, diagnose_log
from ..metrics import evaluate_verdicts
from ..train import TrainConfig

# Faults outside the ten (the ten have gains of 0.8); the bursts are 2-4x the position noise at 10 dB.
NOVEL_FAULTS = {"sensor gain 0.5": custom_fault(lam=0.5), "actuator gain 0.5": custom_fault(rho=0.5),
                "sensor noise bursts 0.5 rad": custom_fault(burst_std=0.5),
                "actuator dead zone 2 N m": custom_fault(dead_zone=2.0)}
# The known class of the same kind as a novel fault, at another size (F7 reads 80 %, F2 delivers 80 %):
# naming it is not wrong, so it is counted apart from the wrong known classes (issue 10: "unknown fault"
# more often than any single wrong known class).
NOVEL_KIN = {"sensor gain 0.5": "F7", "actuator gain 0.5": "F2"}


@dataclass
class TransferPlan:
    joints: tuple[int, ...] = (1, 3, 6)
    # 24 arms with a run of every fault each: on development arms (seed 80,000, not the targets') the
    # calibrated 1-joint accuracy was 94.7 % with 8 arms (one run a fault each), 95.0 % with 24 arms
    # and 8 runs a fault, 98.9 % with 8 arms and 24 runs a fault or 24 arms (outside the ranges 63,
    # 59, 71 and 76 %); 20 epochs instead of 10 changed nothing on 8 arms.
    train_arms: int = 24
    runs_per_fault: int = 24  # training, spread over the arms: one run a fault on each
    # of them with a mid-run onset (simulate --onset random), on the arms the whole-run faults leave: on
    # development arms (tests/bench/bench_onset.py) half took the median delay from 2.3-2.6 s to 0.5-1.0 s
    onset_share: float = 0.5
    normal_runs: int = 3  # per training arm, for its normal part
    duration_s: float = 40.0
    window: int = 216
    stride: int = 76
    epochs: int = 20
    patience: int = 5
    targets_inside: int = 1
    targets_outside: int = 1
    calibration_runs: int = 10  # normal runs of each target arm
    calibration_s: float = 40.0
    test_runs_per_fault: int = 2  # per target arm
    normal_test_runs: int = 2  # of 120 s, per target arm: false alarms
    normal_test_s: float = 120.0
    novel_runs: int = 2  # per novel fault and target arm
    onset_runs: int = 1  # per fault and target arm, onset at onset_s
    onset_s: float = 20.0
    seed: int = 0
    target_seed: int = 50_000  # target arms and their runs: seeds no training run uses


QUICK_TRANSFER = TransferPlan(joints=(1, 3), train_arms=3, runs_per_fault=3, normal_runs=2, duration_s=12.0,
                              stride=58, epochs=3, patience=3, targets_inside=1, targets_outside=1,
                              calibration_runs=5, calibration_s=30.0, test_runs_per_fault=1, normal_test_runs=1, normal_test_s=20.0,
                              novel_runs=1, onset_runs=1, onset_s=6.0)


def _digest(*parts) -> str:
    """A short key of plain values (their repr: dataclasses of numbers and strings, lists, tuples)."""
    return hashlib.sha256(repr(parts).encode()).hexdigest()[:10]


def _window_metrics(diag: Diagnoser, data) -> dict:
    """Ten-class verdict accuracy, per-class recall, localisation and normal-window false alarms."""
    ws = diag.windows(data)
    proba, health, verdict, _ = diag.assess_windows(ws)
    m = evaluate_verdicts(ws.y, verdict, proba, health, diag.health and diag.health.threshold, ws.run, ws.joint)
    return {"windows": m["windows"], "accuracy": m["accuracy"], "network_accuracy": m["network_accuracy"],
            "recall": {k: c["recall"] for k, c in m["per_class"].items() if c["support"]},
            "normal_window_fpr": m["health"]["normal_windows_false_alarms"], "localised": m["localisation"]["share"]}


def _is_fault(verdict: str | None) -> bool:
    """A joint's run verdict names a fault (known or unknown); None: the joint had no verdict at all."""
    return verdict not in (None, NORMAL.id)


def _run_verdicts(diag: Diagnoser, files) -> list[dict]:
    return [diagnose_log(f, diag).summary() for f in files]


def _healthy_joints(runs: list[dict]) -> dict:
    """The healthy joints of the faulty runs and how many of them got a fault verdict of their own: on an arm
    of several joints the faulty one is to be named and the others to stay normal."""
    healthy = [j for r in runs if any(j["truth"] not in (None, NORMAL.id) for j in r["per_joint"])
               for j in r["per_joint"] if j["truth"] == NORMAL.id]
    return {"joints": len(healthy), "with_fault_verdict": sum(_is_fault(j["verdict"]) for j in healthy)}


class Transfer:
    def __init__(self, out: Path, plan: TransferPlan, progress: bool = True):
        self.out, self.plan, self.progress = Path(out), plan, progress
        self.data = self.out / "data"
        self.reused: list[str] = []  # models of an earlier run in the folder: its time is not in this one's

    def log(self, msg: str) -> None:
        if self.progress:
            print(f"[transfer {time.strftime('%H:%M:%S')}] {msg}", flush=True)

    def _config(self, joints: int, duration: float | None = None) -> SimulationConfig:
        return SimulationConfig(duration_s=duration or self.plan.duration_s, joints=joints)

    def _sim_path(self, name: str, faults, runs: int, config, arms, seed: int, **kw) -> Path:
        return self.data / f"{name}-{_digest(list(faults), runs, config, arms, seed, sorted(kw.items()))}"

    def _sim(self, name: str, faults, runs: int, config, arms, seed: int, **kw) -> Path:
        """A folder of simulated runs, named after everything that makes them (a bench of another plan in the
        same folder simulates its own), and whole or absent (simulated aside, renamed when done)."""
        path = self._sim_path(name, faults, runs, config, arms, seed, **kw)
        if not path.exists():
            aside = path.with_name(path.name + ".part")
            shutil.rmtree(aside, ignore_errors=True)
            simulate_folder(aside, list(faults), runs, config, fault_joint="random", seed=seed, arms=arms,
                            progress=self.progress, **kw)
            aside.rename(path)
        return path

    def train(self, joints: int) -> Diagnoser:
        """The model of ``joints``-joint arms, kept in the output folder under a name of its training data and
        settings: a resumed bench of the same plan reuses it, another plan trains its own."""
        p = self.plan
        arms = draw_arms(p.train_arms, joints, p.seed)
        n_onset = round(p.runs_per_fault * p.onset_share)
        whole = (f"train-j{joints}", FAULTS, p.runs_per_fault - n_onset, self._config(joints), arms, p.seed)
        shift = (p.runs_per_fault - n_onset) % len(arms)  # run n of a fault goes to arm n mod K: n from 0 here
        onsets = (f"train-onsets-j{joints}", [f for f in FAULTS if f != NORMAL], n_onset, self._config(joints),
                  arms[shift:] + arms[:shift], p.seed + 1)
        names = [self._sim_path(*whole, normal_runs=p.normal_runs).name] + \
            ([self._sim_path(*onsets, onset_s="random").name] if n_onset else [])
        path = self.out / f"model-j{joints}-{_digest(names, p.window, p.stride, p.epochs, p.patience, p.seed)}.pt"
        if path.exists():
            self.reused.append(path.name)
            return Diagnoser.load(path)
        folders = [self._sim(*whole, normal_runs=p.normal_runs)]
        if n_onset:
            folders.append(self._sim(*onsets, onset_s="random"))
        data = load_windows(folders, "multi", p.window, p.stride, progress=self.progress)
        res = fit_on_windows(data, "resnet", "multi", "run", TrainConfig(epochs=p.epochs, patience=p.patience,
                                                                         seed=p.seed), progress=self.progress)
        self.log(f"{joints} joint(s): trained on {len(data)} runs of {p.train_arms} arms in {res.seconds:.0f} s, "
                 f"validation {100 * res.diagnoser.metrics['val']['accuracy']:.2f} %")
        res.diagnoser.save(path)
        return res.diagnoser

    def target(self, diag: Diagnoser, joints: int, k: int, arm) -> dict:
        p = self.plan
        tag = f"j{joints}-{arm.arm_id}"
        seed = p.target_seed + 1000 * k + joints
        calib = self._sim(f"calib-{tag}", [NORMAL], p.calibration_runs, self._config(joints, p.calibration_s),
                          [arm], seed)
        test = self._sim(f"test-{tag}", FAULTS, p.test_runs_per_fault, self._config(joints), [arm], seed + 1)
        cal, report = calibrate(diag, load_calibration(diag, calib, progress=False))
        data = diag.read_logs(test, progress=False)
        row = {"joints": joints, "arm": arm.arm_id, "calibrated": _window_metrics(cal, data),
               "calibration_s": report["seconds"]}
        try:
            row["uncalibrated"] = _window_metrics(diag, data)
        except Exception as err:  # noqa: BLE001 - e.g. no pooled torque model for this arm
            row["uncalibrated"] = {"error": str(err)}
        normal = self._sim(f"normal-{tag}", [NORMAL], p.normal_test_runs, self._config(joints, p.normal_test_s),
                           [arm], seed + 2)
        runs = _run_verdicts(cal, sorted(normal.glob("*.mcap")))
        nd = diag.read_logs(normal, progress=False)
        row["normal_runs"] = {"runs": len(runs), "with_fault_verdict": sum(any(_is_fault(j["verdict"]) for j in r[
            "per_joint"]) for r in runs), "window_fpr": _window_metrics(cal, nd)["normal_window_fpr"]}
        novel = {}
        for n, (name, fault) in enumerate(NOVEL_FAULTS.items()):
            folder = self._sim(f"novel{n}-{tag}", [fault], p.novel_runs, self._config(joints), [arm], seed + 3 + n)
            rs = _run_verdicts(cal, sorted(folder.glob("*.mcap")))
            verdicts = [max(r["per_joint"], key=lambda j: j["fault_windows"])["verdict"] for r in rs]
            wrong = set(verdicts) - {None, "unknown", NORMAL.id, NOVEL_KIN.get(name)}  # the wrong known classes
            novel[name] = {"runs": len(rs), "fault": sum(map(_is_fault, verdicts)),
                           "unknown": sum(v == "unknown" for v in verdicts),
                           "kin": verdicts.count(NOVEL_KIN[name]) if name in NOVEL_KIN else None,
                           "top_wrong": max([verdicts.count(v) for v in wrong], default=0),
                           "verdicts": {v: verdicts.count(v) for v in sorted(set(verdicts), key=str)}}
        row["novel"] = novel
        onset = self._sim(f"onset-{tag}", FAULTS[:-1], p.onset_runs, self._config(joints), [arm], seed + 9,
                          onset_s=p.onset_s)
        delays, missed = [], 0
        onset_runs = _run_verdicts(cal, sorted(onset.glob("*.mcap")))
        for r in onset_runs:
            d = [j["detection_delay_s"] for j in r["per_joint"] if j["truth"] not in (None, NORMAL.id)]
            if d and d[0] is not None:
                delays.append(d[0])
            else:
                missed += 1
        row["onset"] = {"delays_s": delays, "missed": missed}
        row["healthy_joints"] = {"test": _healthy_joints(_run_verdicts(cal, sorted(test.glob("*.mcap")))),
                                 "onset": _healthy_joints(onset_runs)}
        self.log(f"{tag}: calibrated {100 * row['calibrated']['accuracy']:.2f} %, uncalibrated "
                 f"{100 * row['uncalibrated'].get('accuracy', float('nan')):.2f} %, localised "
                 f"{_pct(row['calibrated']['localised'])} %, normal runs with a fault verdict "
                 f"{row['normal_runs']['with_fault_verdict']}/{row['normal_runs']['runs']}")
        return row

    def run(self) -> dict:
        """Every condition; each finished target is journalled (``rows.jsonl``) and the report rewritten,
        so an interrupted bench leaves its tables and resumes where it stopped."""
        p = self.plan
        t0 = time.perf_counter()
        journal = self.out / "rows.jsonl"
        done = {}
        if journal.exists():
            for line in journal.read_text().splitlines():
                row = json.loads(line)
                if row.get("plan") == asdict(p) and set(row["novel"]) == set(NOVEL_FAULTS) and \
                        all("top_wrong" in v for v in row["novel"].values()) and "healthy_joints" in row:
                    done[(row["joints"], row["arm"])] = row
        rows = []
        for joints in p.joints:
            targets = [("inside", a) for a in draw_arms(p.targets_inside, joints, p.target_seed)]
            targets += [("outside", a) for a in draw_arms(p.targets_outside, joints, p.target_seed, outside=True)]
            diag = None
            for k, (where, arm) in enumerate(targets):
                row = done.get((joints, arm.arm_id))
                if row is None:
                    diag = diag or self.train(joints)
                    row = {"where": where, **self.target(diag, joints, k, arm), "plan": asdict(p)}
                    self.out.mkdir(parents=True, exist_ok=True)
                    with open(journal, "a") as f:
                        f.write(json.dumps(row, default=float) + "\n")
                rows.append(row)
                write_transfer_report(self.out, self._results(rows, t0, partial=True))
        return self._results(rows, t0, partial=False)

    def _results(self, rows: list[dict], t0: float, partial: bool) -> dict:
        return {"plan": asdict(self.plan), "rows": rows, "seconds": time.perf_counter() - t0, "smooth": SMOOTH,
                "partial": partial, "reused_models": self.reused}


def _pct(v) -> str:
    return "-" if v is None else f"{100 * v:.2f}"


def write_transfer_report(out: Path, results: dict) -> Path:
    """transfer.md (one table per condition) and transfer.json."""
    rows = results["rows"]
    total = f"Total {results['seconds'] / 60:.1f} min"
    if results.get("partial"):
        total += " so far (partial: the conditions finished until now)"
    if results.get("reused_models"):
        total += f" (with {', '.join(results['reused_models'])} of an earlier run in this folder)"
    md = ["# jointdiag bench --transfer", "", f"Plan: {json.dumps(results['plan'])}", "", total + ".", ""]
    for joints in sorted({r["joints"] for r in rows}):
        for where in ("inside", "outside"):
            sel = [r for r in rows if r["joints"] == joints and r["where"] == where]
            if not sel:
                continue
            md += [f"## {joints} joint(s), target arms {where} the training ranges", "",
                   "| arm | uncalibrated acc. (%) | calibrated acc. (%) | faulty joint named (%) | "
                   "lowest class recall (%) | healthy joints of faulty runs with a fault verdict (whole-run / "
                   "onset runs) | normal runs with a fault verdict | normal window FPR (%) | "
                   "novel faults: fault / unknown / same kind / top wrong known (runs) | "
                   "onset delay median / max (s) |",
                   "|---|---|---|---|---|---|---|---|---|---|"]
            for r in sel:
                c, u = r["calibrated"], r["uncalibrated"]
                low = min(c["recall"].items(), key=lambda kv: kv[1])
                novel = "; ".join(f"{k}: {v['fault']}/{v['unknown']}/{'-' if v['kin'] is None else v['kin']}/"
                                  f"{v['top_wrong']} of {v['runs']}" for k, v in r["novel"].items())
                d = r["onset"]["delays_s"]
                delay = f"{np.median(d):.2f} / {max(d):.2f}" if d else "-"
                delay += f" ({r['onset']['missed']} missed)" if r["onset"]["missed"] else ""
                healthy = " / ".join(f"{h['with_fault_verdict']}/{h['joints']}" if h["joints"] else "-"
                                     for h in (r["healthy_joints"]["test"], r["healthy_joints"]["onset"]))
                md.append(f"| {r['arm']} | {_pct(u.get('accuracy'))} | {_pct(c['accuracy'])} | "
                          f"{_pct(c['localised'])} | {low[0]} {_pct(low[1])} | {healthy} | "
                          f"{r['normal_runs']['with_fault_verdict']}/{r['normal_runs']['runs']} | "
                          f"{_pct(r['normal_runs']['window_fpr'])} | {novel} | {delay} |")
            md.append("")
    out.mkdir(parents=True, exist_ok=True)
    (out / "transfer.md").write_text("\n".join(md))
    (out / "transfer.json").write_text(json.dumps(results, indent=1, default=float))
    return out / "transfer.md"


def run_transfer(out: str | Path, quick: bool = False, progress: bool = True) -> Path:
    plan = QUICK_TRANSFER if quick else TransferPlan()
    t = Transfer(Path(out) / ("transfer-quick" if quick else "transfer"), plan, progress)
    return write_transfer_report(t.out, t.run())
