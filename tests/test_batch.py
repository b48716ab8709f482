"""`jointdiag batch`: tables read with Polars, bad logs as error rows, resume, both engines agree."""

import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from diagnose import TrainConfig
from diagnose import fit_on_windows, load_windows
from replay import get_fault, read_joint_log
from replay import simulate_folder
from replay import SimulationConfig


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("batch")
    faults = [get_fault(f) for f in ("F3", "F8", "F10")]
    simulate_folder(root / "train", faults, 3, SimulationConfig(duration_s=8.0), seed=1, progress=False)
    ws = load_windows(root / "train", "multi", window=100, stride=25, progress=False)
    res = fit_on_windows(ws, "resnet", "multi", "run", TrainConfig(epochs=3), progress=False)
    res.attach_maps()
    model = root / "m.pt"
    res.diagnoser.save(model)
    logs = root / "logs"
    simulate_folder(logs, faults, 2, SimulationConfig(duration_s=6.0), seed=50, progress=False)
    simulate_folder(logs, [get_fault("F3")], 1, SimulationConfig(duration_s=6.0), onset_s=3.0, seed=51, progress=False)
    good = sorted(logs.glob("*.mcap"))[0].read_bytes()
    (logs / "truncated.mcap").write_bytes(good[: len(good) // 3])
    (logs / "notes.mcap").write_text("not a log")
    from foreign import write_foreign_log
    t = 10**18 + np.arange(300, dtype=np.int64) * 10_000_000
    write_foreign_log(logs / "foreign.mcap", t, [["a"]] * 300, np.zeros((300, 1)), np.zeros((300, 1)), np.zeros((300, 1)))
    return model, logs


def test_batch_tables_and_summary(cli, setup, tmp_path):
    model, logs = setup
    out = tmp_path / "report"
    proc = cli("batch", logs, "--model", model, "--out", out, "--json", check_rc=0)
    s = json.loads(proc.stdout)
    assert s["runs"] == 10 and s["errors"] == 3 and s["ok"] == 7 and s["skipped"] == 0
    runs = pl.read_parquet(out / "runs.parquet")
    assert runs.height == 10 and set(runs["status"]) == {"ok", "error"}
    errors = runs.filter(pl.col("status") == "error")
    msgs = " ".join(errors["message"])
    assert "not an MCAP file" in msgs and "need the reference and command topic" in msgs
    assert "cut off" in msgs
    ok = runs.filter(pl.col("status") == "ok")
    assert ok["content_hash"].str.len_chars().min() == 64 and ok["model_id"].n_unique() == 1
    assert ok.filter(pl.col("truth") == "F3")["detection_delay_s"].drop_nulls().len() >= 1
    onset = ok.filter(pl.col("onset_s") == 3.0)
    assert onset.height == 1 and onset["truth"][0] == "F3"
    windows = pl.read_parquet(out / "windows.parquet")
    assert windows.height == ok["windows"].sum()
    assert {"run_id", "file", "joint", "start_s", "end_s", "class_id", "class_name", "confidence", "p_F1",
            "p_F10", "truth_id"} <= set(windows.columns)
    total = windows.select(sum(pl.col(f"p_F{i}") for i in range(1, 11)).alias("s"))["s"]
    assert (total - 1).abs().max() < 1e-4
    assert s["run_accuracy"] is not None and len(s["confusion"]) == 10
    # Chunks, parts and the consolidation add nothing and lose nothing: the tables are the plain
    # per-log function's rows, computed on one BLAS thread as the CLI does (cli.main: a second
    # thread sums in another order, and the health scores differ in their last bits).
    from threadpoolctl import threadpool_limits

    from diagnose import Diagnoser, analyse_log
    from diagnose.batch.parts import RUN_SCHEMA, WINDOW_SCHEMA
    from replay import file_hash

    diag = Diagnoser.load(model)
    with threadpool_limits(limits=1, user_api="blas"):
        rows = [analyse_log(p, diag, file_hash(p)) for p in sorted(logs.glob("*.mcap"))]
    expected_runs = pl.DataFrame([r for log_runs, _ in rows for r in log_runs], schema=RUN_SCHEMA)
    assert runs.drop("processing_s").sort("file").equals(expected_runs.drop("processing_s").sort("file"))
    expected_windows = pl.concat([pl.DataFrame(w, schema=WINDOW_SCHEMA) for _, w in rows])
    assert windows.sort("file", "joint", "end_s").equals(expected_windows.sort("file", "joint", "end_s"))


def test_rerun_skips_what_is_done(cli, setup, tmp_path):
    model, logs = setup
    out = tmp_path / "report"
    cli("batch", logs, "--model", model, "--out", out, check_rc=0)
    before = pl.read_parquet(out / "runs.parquet").sort("file")
    proc = cli("batch", logs, "--model", model, "--out", out, check_rc=0)
    assert "0 processed, 10 skipped (already done)" in proc.stdout
    after = pl.read_parquet(out / "runs.parquet").sort("file")
    assert before.drop("processing_s").equals(after.drop("processing_s"))
    # Another precision is another result: nothing is skipped, and the verdicts hold.
    proc = cli("batch", logs, "--model", model, "--out", out, "--precision", "bf16", check_rc=0)
    assert "10 processed, 0 skipped" in proc.stdout
    bf16 = pl.read_parquet(out / "runs.parquet").sort("file")
    assert bf16["verdict"].to_list() == before["verdict"].to_list()
    # Other code (an upgrade, an edited verdict rule) is another result too: the sources copied, run from
    # there (the same code elsewhere: the same rows), then with one comment added.
    src = tmp_path / "src"
    for package in ("replay", "diagnose"):
        shutil.copytree(Path(__import__(package).__file__).parent, src / package,
                        ignore=shutil.ignore_patterns("__pycache__"))
    proc = cli("batch", logs, "--model", model, "--out", out, check_rc=0, cwd=src)
    assert "0 processed, 10 skipped" in proc.stdout
    with open(src / "diagnose" / "health.py", "a") as f:
        f.write("# edited\n")
    proc = cli("batch", logs, "--model", model, "--out", out, check_rc=0, cwd=src)
    assert "10 processed, 0 skipped" in proc.stdout
    assert pl.read_parquet(out / "runs.parquet").sort("file")["verdict"].to_list() == before["verdict"].to_list()


def test_the_summary_counts_false_alarms_of_normal_runs_alone_and_says_how_many_errors_it_leaves_out(cli, setup,
                                                                                                      tmp_path):
    """A batch of normal runs only is the false-alarm check: its text summary says how many had a fault verdict (it
    said nothing without a faulty run beside them). Past five errors it says how many more there are."""
    model, logs = setup
    normal = sorted(logs.glob("F10-*.mcap"))
    for k in range(7):
        (tmp_path / f"bad{k}.mcap").write_text(f"not a log {k}")  # (a content seen before is skipped)
    proc = cli("batch", *normal, *sorted(tmp_path.glob("bad*.mcap")), "--model", model, "--out", tmp_path / "b",
               check_rc=0)
    s = json.loads(cli("batch", *normal, "--model", model, "--out", tmp_path / "j", "--json", check_rc=0).stdout)
    assert s["normal_runs"] == len(normal) == 2 and "faulty_runs" in s and not s["faulty_runs"]
    assert f"  {s['false_alarm_runs']} of 2 normal run(s) with a fault verdict" in proc.stdout, proc.stdout
    assert "faulty joint named" not in proc.stdout
    assert proc.stdout.count("  error: ") == 5 and "... and 2 more error(s)" in proc.stdout, proc.stdout


def _logs_in_parts(parts) -> int:
    files = list(parts.glob("*.runs.parquet")) if parts.exists() else []
    return pl.scan_parquet(files).select(pl.len()).collect().item() if files else 0


def test_interrupted_batch_keeps_finished_runs_and_resumes(setup, tmp_path):
    model, logs = setup
    many = tmp_path / "many"
    simulate_folder(many, [get_fault("F10")], 12, SimulationConfig(duration_s=6.0), seed=3, progress=False)
    out = tmp_path / "report"
    cmd = [sys.executable, "-m", "diagnose.cli", "batch", str(many), "--model", str(model), "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    parts = out / "parts"
    deadline = time.time() + 60
    while time.time() < deadline and _logs_in_parts(parts) < 2:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    done = _logs_in_parts(parts)
    assert 2 <= done
    if done < 12:  # it was still running: the interruption was reported and the tables hold what finished
        assert proc.returncode == 130 and "interrupted" in err
        assert pl.read_parquet(out / "runs.parquet").height == done
    again = subprocess.run(cmd, capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    assert f"{12 - done} processed, {done} skipped" in again.stdout
    assert pl.read_parquet(out / "runs.parquet").height == 12


def test_local_pool_and_ray_give_the_same_tables(cli, setup, tmp_path):
    pytest.importorskip("ray", reason="the ray extra is installed by the README's test command")
    model, logs = setup
    a, b, c = tmp_path / "one", tmp_path / "pool", tmp_path / "ray"
    cli("batch", logs, "--model", model, "--out", a, check_rc=0)
    cli("batch", logs, "--model", model, "--out", b, "--workers", "2", check_rc=0)
    env_proc = cli("batch", logs, "--model", model, "--out", c, "--engine", "ray", "--workers", "2")
    assert env_proc.returncode == 0, env_proc.stderr
    tables = []
    for out in (a, b, c):
        runs = pl.read_parquet(out / "runs.parquet").drop("processing_s").sort("file")
        wins = pl.read_parquet(out / "windows.parquet").sort("file", "joint", "end_s")
        tables.append((runs, wins))
    for runs, wins in tables[1:]:
        assert runs.equals(tables[0][0])
        assert wins.equals(tables[0][1])


def test_batch_with_recordings(cli, setup, tmp_path):
    model, logs = setup
    out = tmp_path / "report"
    cli("batch", *sorted(logs.glob("F8-*.mcap")), "--model", model, "--out", out, "--rrd", check_rc=0)
    assert sorted(p.name for p in (out / "rrd").glob("*.rrd")) == ["F8-sensor-stuck-0000.rrd", "F8-sensor-stuck-0001.rrd"]


def test_batch_bad_model(cli, setup, tmp_path):
    _, logs = setup
    proc = cli("batch", logs, "--model", tmp_path / "none.pt", "--out", tmp_path / "r")
    assert proc.returncode == 2 and "no such model file" in proc.stderr and proc.stderr.count("\n") == 1
    assert not list((tmp_path / "r").iterdir())  # no table, no temporary file, no empty parts folder left


def test_batch_of_no_logs_leaves_no_folder(cli, setup, tmp_path):
    model, _ = setup
    proc = cli("batch", tmp_path / "nope", "--model", model, "--out", tmp_path / "r")
    assert proc.returncode == 2 and "nope" in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
    assert not (tmp_path / "r").exists()


def test_tables_gather_parts_into_row_groups(setup, tmp_path, monkeypatch):
    """The tables are the same whether the parts' rows go out one row group a part or gathered."""
    import pyarrow.parquet as pq
    from diagnose import run_batch
    from diagnose.batch import engines, parts

    model, logs = setup
    monkeypatch.setattr(engines, "CHUNK_BYTES", 1)  # a chunk, and a part, a log
    gathered = run_batch([logs], model, tmp_path / "gathered", progress=False)
    monkeypatch.setattr(parts, "ROW_GROUP_BYTES", 1)  # written after every part
    each = run_batch([logs], model, tmp_path / "each", progress=False)

    def same(summary):  # the rates are timings; means may differ in the last bit (summation order)
        return {k: round(v, 9) if isinstance(v, float) else v for k, v in summary.items()
                if k not in ("windows_per_s", "runs_per_s")}

    assert same(gathered.summary) == same(each.summary)
    assert gathered.processed == each.processed == 10
    for name, order in (("runs", ["file"]), ("windows", ["file", "joint", "end_s"])):
        a, b = (pq.ParquetFile(r.out / f"{name}.parquet").metadata for r in (gathered, each))
        assert a.num_row_groups == 1
        assert b.num_row_groups == (10 if name == "runs" else 7)  # the 3 error logs have no windows
        ta, tb = (pl.read_parquet(r.out / f"{name}.parquet").drop("processing_s", strict=False).sort(order)
                  for r in (gathered, each))
        assert ta.equals(tb)


def test_chunks_keep_the_order_and_share_out_the_log_data(tmp_path, monkeypatch):
    from diagnose.batch import engines

    paths = []
    for i, size in enumerate([1000] * 95 + [20_000] * 5):
        p = tmp_path / f"{i:03d}.mcap"
        p.write_bytes(b"x" * size)
        paths.append(str(p))
    chunks = engines.chunks(paths, 2)
    assert [p for c in chunks for p in c] == paths  # every log once, in order
    assert engines.CHUNKS_PER_WORKER <= len(chunks) <= 4 * engines.CHUNKS_PER_WORKER
    monkeypatch.setattr(engines, "CHUNK_BYTES", 3000)  # the cap: a chunk holds at most ~3 kB of logs
    capped = engines.chunks(paths, 1)
    assert [len(c) for c in capped[:31]] == [3] * 31 and [len(c) for c in capped[-4:]] == [1] * 4  # a big log alone
    assert engines.chunks(paths[:3], 4) == [[p] for p in paths[:3]]


def test_logs_without_a_judged_window_or_without_a_readable_one_leave_a_summary(cli, setup, tmp_path):
    """A log whose efforts are NaN after its first half second has no window with all its samples (no verdict,
    counted apart), one whose efforts are all NaN is an error row saying so, and a batch of which no log could be
    read still prints its one-line summary (all three once raised tracebacks; the all-NaN log was a no verdict),
    and exits 2 (it exited 0: a script went on as if the batch had diagnosed something)."""
    from robots import rewrite_joint_states

    model, logs = setup
    good = sorted(logs.glob("F10-*.mcap"))[0]
    nan = rewrite_joint_states(good, tmp_path / "nan-effort.mcap", topic="/joint_states",
                               edit=lambda t, names, pos, vel, eff: (pos, vel, np.where(t[:, None] > 0.5, np.nan, eff)))
    dead = rewrite_joint_states(good, tmp_path / "dead-effort.mcap", topic="/joint_states",
                                edit=lambda t, names, pos, vel, eff: (pos, vel, np.full_like(eff, np.nan)))
    proc = cli("batch", nan, good, dead, "--model", model, "--out", tmp_path / "a", check_rc=0)
    assert "Traceback" not in proc.stderr and "3 processed" in proc.stdout, proc.stderr
    assert f"error: {dead}: its effort of joint_1 is NaN throughout" in proc.stdout, proc.stdout
    s = json.loads(cli("batch", nan, good, "--model", model, "--out", tmp_path / "b", "--json", check_rc=0).stdout)
    assert s["ok"] == 2 and sum(s["verdicts"].values()) == 2 and s["verdicts"].get("no verdict") == 1, s["verdicts"]
    proc = cli("batch", logs / "notes.mcap", "--model", model, "--out", tmp_path / "c")
    assert "Traceback" not in proc.stderr and "1 error(s)" in proc.stdout and "not an MCAP file" in proc.stdout
    assert proc.returncode == 2 and proc.stderr.startswith("jointdiag batch: error: no log could be diagnosed: "
                                                           f"{logs / 'notes.mcap'}: not an MCAP file"), proc.stderr
    assert (tmp_path / "c" / "runs.parquet").exists()  # the error rows are the table a user reads


def test_a_log_cut_off_mid_recording_is_diagnosed_and_says_so(cli, setup, tmp_path):
    """A log cut off after some complete chunks is read to the last of them, as replay and inspect read it:
    its row is ok and its message says how much was read (batch once reported it ok with no word)."""
    model, logs = setup
    whole = sorted(logs.glob("F10-*.mcap"))[0].read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(whole[: len(whole) * 4 // 5])
    proc = cli("batch", cut, "--model", model, "--out", tmp_path / "r", check_rc=0)
    assert f"warning: {cut}: the recording is cut off; read" in proc.stdout and "0 error(s)" in proc.stdout, proc.stdout
    run = pl.read_parquet(tmp_path / "r" / "runs.parquet").row(0, named=True)
    assert run["status"] == "ok" and run["windows"] > 0 and "cut off" in run["message"], run
    s = json.loads(cli("batch", cut, "--model", model, "--out", tmp_path / "j", "--json", check_rc=0).stdout)
    assert len(s["warning_messages"]) == 1 and s["ok"] == 1


def test_an_alarm_before_a_faulty_runs_onset_is_counted_a_false_alarm(cli, setup, tmp_path):
    """Only normal runs counted false alarms; an alarm before a fault's onset is one too."""
    from robots import rewrite_joint_states

    model, logs = setup
    onset_log = next(p for p in sorted(logs.glob("F3-*.mcap"))  # the run whose fault starts at 3 s
                     if (log := read_joint_log(p)).ground_truth[-1].time_ns > log.time_ns[0])

    def kick(t, names, pos, vel, eff):  # the effort 20 N m off for a second, well before the onset
        eff = eff.copy()
        eff[(t - t[0] > 0.5) & (t - t[0] < 1.5)] += 20.0
        return pos, vel, eff

    early = rewrite_joint_states(onset_log, tmp_path / "early.mcap", topic="/joint_states", edit=kick)
    for log in (onset_log, early):
        out = tmp_path / f"s-{log.stem}"
        s = json.loads(cli("batch", log, "--model", model, "--out", out, "--json", check_rc=0).stdout)
        run = pl.read_parquet(out / "runs.parquet").row(0, named=True)
        assert run["onset_s"] == 3.0 and s["faulty_runs"] == 1 and s["false_alarm_runs"] == 0, run
        # the windows' own verdicts: was one flagged that ended before the onset?
        flagged = pl.read_parquet(out / "windows.parquet").filter(pl.col("verdict").is_not_null()
                                                                 & (pl.col("verdict") != "F10"))
        assert s["pre_onset_alarm_runs"] == int(flagged.filter(pl.col("end_s") < 3.0).height > 0), (s, run)
    assert flagged["end_s"].min() < 2.0 and s["pre_onset_alarm_runs"] == 1  # the kick is flagged, and counted


def test_a_fault_outside_the_ten_is_its_own_truth_not_normal(cli, setup, tmp_path):
    """A custom fault's ground truth ("custom", none of the ten) was skipped, so its joint read as normal after the
    onset: batch counted the run among the normal ones (a false alarm if flagged), evaluate its windows as F10, and
    replay scored its verdicts against F10. Now its truth is ``other`` from its onset, apart from the ten."""
    from replay import custom_fault

    model, logs = setup
    folder = simulate_folder(tmp_path / "custom", [custom_fault(rho=0.5)], 1, SimulationConfig(duration_s=6.0),
                             onset_s=3.0, seed=52, progress=False).out_dir
    (custom,) = folder.glob("*.mcap")
    normal = sorted(logs.glob("F10-*.mcap"))
    s = json.loads(cli("batch", custom, *normal, "--model", model, "--out", tmp_path / "b", "--json",
                       check_rc=0).stdout)
    assert s["normal_runs"] == len(normal) and s["outside_runs"] == 1, s
    runs = pl.read_parquet(tmp_path / "b" / "runs.parquet").filter(pl.col("file") == str(custom))
    assert runs["truth"].to_list() == ["other"] and runs["onset_s"].to_list() == [3.0]
    windows = pl.read_parquet(tmp_path / "b" / "windows.parquet").filter(pl.col("file") == str(custom))
    assert set(windows.filter(pl.col("end_s") > 3.1)["truth_id"]) == {"other"}
    assert set(windows.filter(pl.col("end_s") < 2.9)["truth_id"]) == {"F10"}
    m = json.loads(cli("evaluate", model, custom, "--json", check_rc=0).stdout)
    assert m["per_class"]["F10"]["support"] == m["windows"] <= windows.filter(pl.col("truth_id") == "F10").height
    assert 0 < m["outside"]["windows"] <= windows.filter(pl.col("truth_id") == "other").height
    out = cli("replay", custom, "--model", model, check_rc=0).stdout
    assert "truth a fault outside the ten from 3.00 s" in out, out
