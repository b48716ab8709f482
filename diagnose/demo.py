"""``jointdiag demo``: the main job on built-in defaults, from nothing to an .rrd file.

Simulate a training set (10 faults x N runs of 40 s, SNR 10 dB, half of each fault's runs starting
mid-run; an existing one is reused or topped up), train a ResNet on it, simulate a fresh run that
is normal until the onset and then has the fault, replay it through the model and write
``OUT/demo.rrd``.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from replay import FAULTS, NORMAL, NORMAL_CLASS, RANDOM_ONSET, SimulationConfig, class_index, get_fault, next_indices, \
    prepare_out_dir, simulate_folder

from .dataset import load_windows
from .diagnoser import fit_on_windows
from .diagnosis import format_run
from .train import TrainConfig

DEMO_WINDOW, DEMO_STRIDE = 216, 76  # a sparser stride than the paper's 29: 4x fewer windows, as accurate


def _training_set(train_dir: Path, runs_per_fault: int, seed: int) -> bool:
    """Simulate what ``train_dir`` lacks of ``runs_per_fault`` runs a fault; True when it lacked any.

    A fault's first half of runs (by number) is faulty throughout, the second half starts at a random
    onset (``RANDOM_ONSET``), so the model learns the windows just after a fault starts too and names
    it sooner; the normal runs are normal throughout."""
    have = next_indices(prepare_out_dir(train_dir))
    lacking = []  # (onset, fault, runs to add); a run's number says which half it is in
    for f in FAULTS:
        whole, done = runs_per_fault if f is NORMAL else runs_per_fault // 2, have.get(f.id, 0)
        lacking += [(0.0, f, whole - done), (RANDOM_ONSET, f, runs_per_fault - max(done, whole))]
    for onset in (0.0, RANDOM_ONSET):  # whole-run first, so they take the first numbers
        by_count: dict[int, list] = {}  # faults missing the same number of runs are simulated together
        for o, f, n in lacking:
            if o == onset and n > 0:
                by_count.setdefault(n, []).append(f)
        for n, faults in by_count.items():
            simulate_folder(train_dir, faults, n, SimulationConfig(), onset_s=onset, seed=seed)
    return any(n > 0 for *_, n in lacking)


def run_demo(out: str | Path, fault_id: str = "F6", onset_s: float = 20.0, runs_per_fault: int = 16,
             epochs: int = 12, seed: int = 0, say=print) -> Path:
    """The four steps, each reported through ``say``; returns the recording's path."""
    from .recording import replay_to_rerun

    t0 = time.perf_counter()
    root = Path(out)
    train_dir, run_dir = root / "demo" / "train", root / "demo" / "run"
    fault = get_fault(fault_id)
    simulated = _training_set(train_dir, runs_per_fault, seed)
    say(f"1/4 {'simulated' if simulated else 'reused'} {len(FAULTS) * runs_per_fault} training runs "
        f"({len(FAULTS)} faults x {runs_per_fault}, 40 s, SNR 10 dB; half of each fault's runs start mid-run) "
        f"in {train_dir}")
    ws = load_windows(train_dir, "multi", DEMO_WINDOW, DEMO_STRIDE)
    say(f"    training a ResNet (at most {epochs} epochs) and placing its windows on t-SNE maps: about a minute "
        "on 2 idle cores")  # the longest step: a bar on a terminal, this line where output is a file
    res = fit_on_windows(ws, "resnet", "multi", "run", TrainConfig(epochs=epochs, patience=4, seed=seed))
    res.attach_maps(seed=seed)
    model = root / "demo" / "resnet.pt"
    res.diagnoser.save(model)
    best = max(r["val_acc"] for r in res.diagnoser.classifier.history)
    say(f"2/4 trained a ResNet on {len(res.train_idx):,} windows in {res.seconds:.0f} s "
        f"(validation {100 * best:.2f} %): {model}")
    for old in run_dir.glob("*.mcap") if run_dir.exists() else []:
        old.unlink()  # the demo run is regenerated every time
    summary = simulate_folder(run_dir, [fault], 1, SimulationConfig(), onset_s=onset_s, seed=seed + 7919,
                              progress=False)
    log_path = summary.files[0]
    say(f"3/4 simulated a fresh run, normal until {onset_s:g} s, then {fault.label}: {log_path}")
    (result,), rrd, _ = replay_to_rerun(log_path, model, save=root / "demo.rrd")
    say("4/4 " + format_run(result.summary()))
    pred = result.smoothed()[:, 0]
    before, after = pred[result.end_s < onset_s], pred[result.start_s >= onset_s]
    say(f"before the onset {100 * np.mean(before == NORMAL_CLASS):.0f} % of windows read normal; after it "
        f"{100 * np.mean(after == class_index(fault.id)):.0f} % read {fault.label}")
    say(f"wrote {rrd} in {time.perf_counter() - t0:.0f} s. Open it with:  rerun {rrd}\n"
        f"or serve it to a browser:  jointdiag replay {log_path} --model {model} --serve")
    return rrd
