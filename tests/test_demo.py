"""``jointdiag demo``'s training set: half of each fault's runs start mid-run, and a second demo reuses it."""

from diagnose.demo import run_demo
from replay import FAULTS, NORMAL, read_joint_log


def test_the_demo_trains_on_mid_run_onsets_and_reuses_its_set(tmp_path):
    said = []
    rrd = run_demo(tmp_path, runs_per_fault=4, epochs=1, say=said.append)
    assert rrd.stat().st_size > 0 and said[0].startswith("1/4 simulated 40 training runs")
    train = tmp_path / "demo" / "train"
    for fault in FAULTS:
        runs = sorted(train.glob(f"{fault.id}-*.mcap"))
        assert len(runs) == 4, runs
        onsets = [read_joint_log(r).fault_onsets() for r in runs]
        if fault is NORMAL:
            assert onsets == [{}] * 4, onsets
        else:  # runs 0 and 1 faulty throughout, 2 and 3 from drawn times in the middle half of their 40 s
            assert onsets[:2] == [{"joint_1": 0.0}] * 2, (fault, onsets)
            drawn = [o["joint_1"] for o in onsets[2:]]
            assert all(10.0 <= t <= 30.0 for t in drawn) and drawn[0] != drawn[1], (fault, onsets)
    said.clear()
    run_demo(tmp_path, runs_per_fault=4, epochs=1, say=said.append)
    assert said[0].startswith("1/4 reused 40 training runs") and len(list(train.glob("*.mcap"))) == 40
