"""The ``jointdiag`` command line: one sub-command per verb, each with its own --help."""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import textwrap
import warnings

import replay
from replay import ConfigError, JointDiagError

from .kinds import DEFAULT_FALSE_ALARMS_PER_HOUR, MODEL_KINDS, PRECISIONS


class _Parser(argparse.ArgumentParser):
    """argparse that reports a bad argument in one line (exit 2) instead of usage + error."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


class _Version(argparse.Action):
    """``--version``, looked up only when asked for (reading the package metadata costs ~20 ms of every start)."""

    def __init__(self, option_strings, dest, **kw):
        super().__init__(option_strings, dest, nargs=0, help="print the version and exit", **kw)

    def __call__(self, parser, namespace, values, option_string=None):
        print(f"jointdiag {replay.__version__}")
        parser.exit()


def _formatter(prog):
    return argparse.RawDescriptionHelpFormatter(prog, max_help_position=32)


def _onset(value: str) -> float | str:
    """``--onset``: seconds, or random."""
    if value.strip() == replay.RANDOM_ONSET:
        return replay.RANDOM_ONSET
    try:
        return float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a time in seconds or random, got {value!r}")


def _fault_joint(value: str) -> int | str:
    """``--fault-joint``: a 1-based joint number, a name like joint_2 (returns the 0-based index) or random."""
    text = value.strip()
    if text == replay.RANDOM_JOINT:
        return text
    if text.startswith("joint_"):
        text = text[len("joint_"):]
    try:
        k = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a joint number (1, 2, ...), a name (joint_1) or random, "
                                         f"got {value!r}")
    if k < 1:
        raise argparse.ArgumentTypeError(f"joints are numbered from 1, got {value!r}")
    return k - 1


def _snr(value: str) -> float:
    """``--snr-db``: a number in dB; ``inf`` means no noise."""
    try:
        snr = float(value)
    except ValueError:
        snr = math.nan
    if math.isnan(snr):
        raise argparse.ArgumentTypeError(f"SNR must be a number in dB, got {value!r}")
    return snr


DEFAULT_ARMS = 8  # with --runs-per-fault 8, every arm gets one run of each fault
SHOWN_MESSAGES = 5  # batch's errors and warnings printed; all of them are in runs.parquet
DEFAULT_NORMAL_RUNS = 3  # extra normal runs per drawn arm: 4 in all with its F10 run, ~500 windows to fit its normal on


def _add_simulation_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("simulation")
    g.add_argument("--faults", default="all", metavar="all|F1,F3,...",
                   help="fault classes to simulate (default: all ten)")
    g.add_argument("--runs-per-fault", type=int, default=10, metavar="N", help="runs of each fault (default: 10)")
    g.add_argument("--duration", type=float, default=40.0, metavar="S", help="run length in seconds (default: 40)")
    g.add_argument("--rate", type=float, default=100.0, metavar="HZ", help="log rate in Hz (default: 100)")
    g.add_argument("--snr-db", type=_snr, default=10.0, metavar="DB",
                   help="signal-to-noise ratio of the recorded signals, in dB; inf for none (default: 10)")
    g.add_argument("--onset", type=_onset, default=0.0, metavar="S|random",
                   help="time the fault starts; 0 = the whole run is faulty, as in the paper; random: each fault "
                        "run's own, drawn from its seed in the middle half of the run, to train a model that names "
                        "a fault soon after it starts (default: 0)")
    g.add_argument("--joints", type=int, default=1, metavar="N", help="links of the planar arm (default: 1)")
    g.add_argument("--fault-joint", type=_fault_joint, default=0, metavar="K|random",
                   help="joint that gets the fault, 1-based or a name like joint_2, or random: drawn per run "
                        "from its seed (default: 1)")
    g.add_argument("--seed", type=int, default=0, metavar="S", help="seed; same arguments and seed give the same data")
    a = p.add_argument_group("many arms (see 'The simulator' in README.md for the ranges)")
    a.add_argument("--randomize", action="store_true",
                   help="draw --arms arms (links, friction, payload, controller, reference band) from --seed; "
                        "run n of each fault (its number in the folder) goes to arm n mod K")
    a.add_argument("--arms", type=int, default=None, metavar="K",
                   help=f"arms to draw with --randomize (default: {DEFAULT_ARMS}: with --runs-per-fault "
                        f"{DEFAULT_ARMS} each arm gets one run of every fault)")
    a.add_argument("--normal-runs", type=int, default=None, metavar="N",
                   help=f"extra normal (F10) runs per arm, to fit its normal behaviour on "
                        f"(default: {DEFAULT_NORMAL_RUNS} with --randomize, else 0)")
    a.add_argument("--arm-range", action="append", default=[], metavar="NAME=LO:HI",
                   help="change one range of the drawn arms, e.g. payload_kg=0:5 (repeatable; the names are "
                        "the README's table of ranges, and an unknown name lists them)")
    a.add_argument("--outside", type=float, default=None, metavar="X",
                   help="draw every arm parameter outside its range, up to X times beyond it, e.g. 1.5 "
                        "(arms to test transfer on)")


def _simulation_config(args) -> replay.SimulationConfig:
    return replay.SimulationConfig(duration_s=args.duration, rate_hz=args.rate, snr_db=args.snr_db,
                                   joints=args.joints)


def _arm_ranges(texts: list[str]) -> replay.ArmRanges:
    """``--arm-range NAME=LO:HI``, any number of times, over the default ranges."""
    names = dict(replay.ArmRanges().items())
    changes = {}
    for text in texts:
        name, _, span = text.partition("=")
        if name.strip() not in names:
            raise ConfigError(f"--arm-range {text!r}: unknown range {name.strip()!r} (one of {', '.join(names)})")
        try:
            lo, hi = (float(x) for x in span.split(":"))
        except ValueError:
            raise ConfigError(f"--arm-range {text!r}: expected NAME=LO:HI, e.g. payload_kg=0:5") from None
        if name.strip() in changes:
            raise ConfigError(f"--arm-range {name.strip()} given twice; give each range once")
        changes[name.strip()] = (lo, hi)
    return replay.ArmRanges(**{**names, **changes})


def _drawn_arms(args, config: replay.SimulationConfig) -> list[replay.DrawnArm] | None:
    """The arms of --randomize (None without it), each simulated with ``config``'s other settings."""
    if not args.randomize:
        for flag, given in (("--arms", args.arms is not None), ("--arm-range", bool(args.arm_range)),
                            ("--outside", args.outside is not None)):
            if given:
                raise ConfigError(f"{flag} needs --randomize")
        return None
    arms = DEFAULT_ARMS if args.arms is None else args.arms
    if args.outside is not None and not args.outside > 1:  # the library's name for it is beyond
        raise ConfigError(f"--outside must be > 1 (how far past its range a parameter is drawn: 1.5 is up to 1.5 "
                          f"times), got {args.outside:g}")
    outside = {} if args.outside is None else {"outside": True, "beyond": args.outside}
    ranges = _arm_ranges(args.arm_range)
    fastest = ranges.bandwidth_rad_s[1] * (args.outside or 1.0)  # the range's top, as far out as it is drawn
    try:  # checked on the range itself, so that no seed draws an arm the simulator refuses
        dataclasses.replace(config, bandwidth_rad_s=fastest)
    except ConfigError as err:
        beyond = f", drawn up to {args.outside:g} times past it" if args.outside else ""
        raise ConfigError(f"--arm-range bandwidth_rad_s = {ranges.bandwidth_rad_s[0]:g}:{ranges.bandwidth_rad_s[1]:g}"
                          f"{beyond}: {err}") from None
    return replay.draw_arms(arms, args.joints, args.seed, ranges, **outside)


def cmd_simulate(args) -> int:
    faults = replay.parse_faults(args.faults)
    config = _simulation_config(args)
    if isinstance(args.fault_joint, int) and args.fault_joint >= config.joints:
        raise ConfigError(f"--fault-joint joint_{args.fault_joint + 1}: the arm has {config.joints} joint(s), joint_1"
                          + (f" to joint_{config.joints}" if config.joints > 1 else ""))
    arms = _drawn_arms(args, config)
    normal_runs = args.normal_runs if args.normal_runs is not None else DEFAULT_NORMAL_RUNS if arms else 0
    summary = replay.simulate_folder(args.out, faults, args.runs_per_fault, config, onset_s=args.onset,
                                     fault_joint=args.fault_joint, seed=args.seed, arms=arms,
                                     normal_runs=normal_runs)
    added = f" (the folder already held {summary.existing}; new runs are numbered after them)" if summary.existing else ""
    over = f" over {len(arms)} {'outside ' if args.outside else ''}drawn arm(s) ({config.joints} joint(s))" if arms else ""
    extra = f" + {normal_runs} normal run(s){' per arm' if arms else ''}" if normal_runs else ""
    print(f"wrote {len(summary.files)} log(s) to {summary.out_dir}{added}: {len(faults)} fault(s) x "
          f"{args.runs_per_fault} run(s){over}{extra}, {config.duration_s:g} s at {config.rate_hz:g} Hz, "
          f"SNR {config.snr_db:g} dB, {summary.samples:,} samples in {summary.seconds:.1f} s")
    if config.duration_s * config.rate_hz < replay.DEFAULT_WINDOW:
        print(f"note: a run is shorter than the default window ({replay.DEFAULT_WINDOW} samples): train with a "
              "shorter --window to read these logs")
    return 0


def cmd_train(args) -> int:
    from .dataset import load_windows
    from .diagnoser import fit_on_windows
    from .kinds import PAPER_NAMES
    from .train import TrainConfig

    if not replay.find_logs(args.data):
        raise ConfigError(f"{' '.join(args.data)}: holds no .mcap logs")
    replay.prepare_out_file(args.out)  # before the training, not after it
    cfg = TrainConfig(epochs=args.epochs, batch_size=args.batch_size, lr=args.lr, patience=args.patience,
                      seed=args.seed)  # checked before the logs are read
    signals = None if args.signals is None else args.signals.split(",")
    ws = load_windows(args.data, args.input, args.window, args.stride, rate_hz=args.rate, signals=signals,
                      **read_options(args))
    result = fit_on_windows(ws, args.model, args.input, args.split, cfg)
    diag = result.diagnoser
    result.attach_maps(seed=args.seed)
    diag.save(args.out)
    hist = diag.classifier.history
    best = max(hist, key=lambda r: r["val_acc"])
    m = diag.metrics
    test = f", test {100 * m['test']['accuracy']:.2f} % ({m['test']['windows']:,} windows)" if "test" in m else ""
    print(f"trained {PAPER_NAMES[args.model]} ({args.input} input, split by {args.split}) on "
          f"{len(result.train_idx):,} windows of {len(diag.data['files'])} runs in {result.seconds:.1f} s: "
          f"validation {100 * best['val_acc']:.2f} % at epoch {best['epoch']} of {len(hist)}{test}; "
          f"reads {','.join(diag.signals)}; saved {args.out} ({diag.identity})")
    return 0


def cmd_evaluate(args) -> int:
    import json

    from .diagnoser import Diagnoser
    from .diagnosis import check_log_set
    from .metrics import evaluate_verdicts, format_metrics

    diag = Diagnoser.load(args.model, args.precision)
    diag.check_windows(args.window, args.stride, args.model)
    diag.warn_if_uncalibrated(args.model)
    data = diag.read_logs(args.data, diag.stride, **read_options(args))
    check_log_set(data, diag)
    ws = diag.windows(data, outside=True)
    proba, health, verdict, _ = diag.assess_windows(ws)
    m = evaluate_verdicts(ws.y, verdict, proba, health, diag.health and diag.health.threshold, ws.run, ws.joint)
    m.update(model=str(args.model), identity=diag.identity, runs=len(ws.files), precision=diag.classifier.precision)
    if args.json:
        print(json.dumps(m, indent=2))
    else:
        print(f"{args.model} ({diag.identity}, {diag.classifier.precision}) on {len(ws.files)} logs")
        print(format_metrics(m))
    return 0


def _usable(rep: dict, rate_hz: float) -> str:
    """What of the calibration logs' time their usable windows cover, where gaps or missing values took a part,
    and which logs were resampled to the model's rate."""
    from .dataset import SAME_RATE

    usable = rep["usable_seconds"]
    said = "" if usable >= 0.98 * rep["seconds"] else \
        f" (about {usable / 60:.1f} min of it clear of gaps and missing values)"
    resampled = [r for r in rep["source_rates_hz"] if abs(r - rate_hz) > SAME_RATE * rate_hz]
    if resampled:
        said += f" ({len(resampled)} of {len(rep['source_rates_hz'])} log(s) resampled to the model's {rate_hz:g} Hz " \
                f"from {', '.join(f'{r:g}' for r in sorted({round(r, 1) for r in resampled}))} Hz)"
    return said


def _actuator_map(gain: list[float] | None) -> str:
    """The calibrate line's clause on the actuator map (nothing where the command is taken as logged)."""
    if gain is None:
        return ""
    lo, hi = f"{min(gain):.3g}", f"{max(gain):.3g}"
    return f"the command put in the effort's terms (effort per unit of command {lo}{'' if lo == hi else f' to {hi}'}); "


def cmd_calibrate(args) -> int:
    from .calibrate import calibrate, load_calibration
    from .diagnoser import Diagnoser
    from .preprocess import ACTUATOR_LONG_WINDOWS, SIGNATURE_LONG_WINDOWS

    diag = Diagnoser.load(args.model)
    replay.prepare_out_file(args.out)
    data = load_calibration(diag, args.logs, **read_options(args))
    calibrated, rep = calibrate(diag, data, args.false_alarms_per_hour)
    calibrated.save(args.out)
    print(f"calibrated {args.model} ({diag.identity}) to {len(data)} log(s) of {', '.join(rep['joints'])}: "
          f"{rep['seconds'] / 60:.1f} min of normal operation{_usable(rep, diag.rate_hz)}, "
          f"{rep['windows']['fit']:,} windows fitted, "
          f"{rep['windows']['held_out']:,} held out; " + _actuator_map(rep['actuator_gain'])
          + f"health thresholds (features {rep['feature_threshold']:.3g}, "
          f"largest residuals {', '.join(f'{t:.3g}' for t in rep['residual_thresholds'])}"
          + ("" if rep["signature_threshold"] is None else f", sensor signature {rep['signature_threshold']:.3g}")
          + ("" if rep["signature_long_threshold"] is None
             else f" (over {SIGNATURE_LONG_WINDOWS} windows {rep['signature_long_threshold']:.3g})")
          + ("" if rep["actuator_threshold"] is None else f", actuator {rep['actuator_threshold']:.3g}")
          + ("" if rep["actuator_long_threshold"] is None
             else f" (over {ACTUATOR_LONG_WINDOWS} windows {rep['actuator_long_threshold']:.3g})")
          + ("" if rep.get("noise_threshold") is None else f", reading's noise {rep['noise_threshold']:.3g}")
          + ") for "
          f"{rep['false_alarms_per_hour']:g} false alarms an hour a joint ({100 * rep['held_out_normal_verdicts']:.2f} % "
          f"of held-out windows read normal)" + _least_normal(rep["least_normal_log"])
          + f"; saved {args.out} ({calibrated.identity})")
    return 0


def _least_normal(check: dict | None) -> str:
    if check is None:
        return "; one log: no other log judged it"
    if check["share"] == 0:
        return "; each log judged on the others: no window flagged"
    return (f"; the least normal log, judged on the others, {os.path.basename(check['file'])}: "
            f"{100 * check['share']:.1f} % of {check['joint']}'s windows flagged (refused above "
            f"{100 * check['limit']:.0f} %)")


def cmd_bench(args) -> int:
    import time

    from .bench import run_bench

    out = replay.prepare_out_dir(args.out)
    t0 = time.perf_counter()
    if args.transfer:
        from .bench.transfer import run_transfer

        md = run_transfer(out, quick=args.quick)
    else:
        md = run_bench(out, quick=args.quick, report=args.report)
    print(f"bench{' --transfer' if args.transfer else ''}{' --quick' if args.quick else ''} done in "
          f"{(time.perf_counter() - t0) / 60:.1f} min: tables in {md}")
    return 0


def _speed(value: str) -> float | None:
    if value.strip().lower() == "max":
        return None
    try:
        k = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a factor of real time (1, 10, ...) or max, got {value!r}")
    if not k > 0:
        raise argparse.ArgumentTypeError(f"speed must be > 0, got {value!r}")
    return k


def _print_replay(results, out, args_json: bool) -> None:
    """One arm: its summary and windows; several: ``{"arms": [...]}`` of those, one per arm."""
    import json

    from .diagnosis import format_run

    if args_json:
        arms = [{"summary": r.summary(), "windows": r.window_rows()} for r in results]
        print(json.dumps(arms[0] if len(arms) == 1 else {"arms": arms}, indent=1))
        return
    for r in results:
        print(format_run(r.summary()))
    if out:
        print(f"saved {out}; open it with: rerun {out}")


def cmd_replay(args) -> int:
    from .recording import replay_to_rerun

    results, out, proxy = replay_to_rerun(
        args.log, args.model, save=args.save, spawn=args.spawn, serve=args.serve, port=args.port,
        web_port=args.web_port, speed=args.speed, start_s=args.start, end_s=args.end, joint=args.joint,
        read_options=read_options(args))
    _print_replay(results, out, args.json)
    if proxy is not None:
        url = f"http://127.0.0.1:{args.web_port}/?url=rerun%2Bhttp://127.0.0.1:{args.port}/proxy"
        print(f"serving on 127.0.0.1 only: open {url} in a browser, or run "
              f"'rerun --connect rerun+http://127.0.0.1:{args.port}/proxy'; Ctrl-C stops", flush=True)
        try:
            proxy.wait()
        except KeyboardInterrupt:
            pass
        finally:  # never leave the server behind
            proxy.terminate()
    return 0


def cmd_batch(args) -> int:
    import json

    from .batch import run_batch

    if args.workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {args.workers}")
    r = run_batch(args.inputs, args.model, args.out, rrd=args.rrd, workers=args.workers, engine=args.engine,
                  ray_address=args.ray_address, precision=args.precision, read_options=read_options(args))
    s = r.summary
    if args.json:
        print(json.dumps({**s, "processed": r.processed, "skipped": r.skipped, "seconds": r.seconds,
                          "interrupted": r.interrupted, "out": str(r.out)}, indent=1))
    else:
        rate = "" if not s.get("runs_per_s") else f" ({s['runs_per_s']:.2f} logs/s" + (
            "" if s.get("windows_per_s") is None else f", {s['windows_per_s']:,.0f} windows/s") + ")"
        print(f"batch: {r.total} log(s): {r.processed} processed, {r.skipped} skipped (already done), "
              f"{s['errors']} error(s), in {r.seconds:.1f} s{rate}")
        for name, n in s["verdicts"].items():
            print(f"  {n:6d}  {name}")
        for msg in s["error_messages"][:SHOWN_MESSAGES]:
            print(f"  error: {msg}")
        if s["errors"] > SHOWN_MESSAGES:
            print(f"  ... and {s['errors'] - SHOWN_MESSAGES} more error(s): runs.parquet's message column")
        for msg in s["warning_messages"][:SHOWN_MESSAGES]:
            print(f"  warning: {msg}")
        if len(s["warning_messages"]) > SHOWN_MESSAGES:
            print("  ... and more warnings: runs.parquet's message column")
        if s["beyond_calibration_runs"]:
            print(f"  {s['beyond_calibration_runs']} run(s) (a log's arm) move beyond their calibration's motion "
                  "(beyond_calibration_s): the health check never saw such motion (where the reference leaves it, "
                  "only its physics detectors judge); calibrate on logs that cover it")
        if s.get("outside_runs"):
            print(f"  {s['outside_flagged_runs']} of {s['outside_runs']} run(s) of faults outside the ten with a fault "
                  f"verdict ({s['outside_unknown_runs']} unknown)")
        if "run_accuracy" in s:
            delay = "" if s["mean_detection_delay_s"] is None else \
                f"; mean detection delay {s['mean_detection_delay_s']:.2f} s over {s['detected_runs']} runs"
            win = "" if s["window_accuracy"] is None else f", window accuracy {100 * s['window_accuracy']:.2f} %"
            print(f"  against ground truth: run verdict accuracy {100 * s['run_accuracy']:.2f} %{win}{delay}")
            if s["faulty_runs"]:
                print(f"  faulty joint named in {s['localised_runs']} of {s['faulty_runs']} faulty run(s), "
                      f"{s['pre_onset_alarm_runs']} with an alarm before their fault's onset")
            if s["normal_runs"]:
                print(f"  {s['false_alarm_runs']} of {s['normal_runs']} normal run(s) with a fault verdict")
            print("  confusion of run verdicts (rows: truth):")
            print("        " + "".join(f"{c:>8}" for c in s["verdict_classes"]))
            for c, row in zip(s["classes"], s["confusion"]):
                if sum(row):
                    print(f"  {c:>5} " + "".join(f"{v:>8}" for v in row))
        print(f"tables: {r.out / 'runs.parquet'}, {r.out / 'windows.parquet'}")
    if r.interrupted:
        print(f"jointdiag batch: {r.interrupted}: the {r.processed} logs finished are kept; run the same command "
              "again to do the rest", file=sys.stderr)
        return 130
    if s["errors"] and not s["ok"]:  # nothing diagnosed: a script's `batch ... && next` must not go on
        first = s["error_messages"][0] if s["errors"] == 1 else f"all {s['errors']} were error rows (listed above)"
        print(f"jointdiag batch: error: no log could be diagnosed: {first}", file=sys.stderr)
        return 2
    return 0


def cmd_demo(args) -> int:
    from .demo import run_demo

    run_demo(args.out, args.fault, args.onset, args.runs_per_fault, args.epochs, args.seed,
             say=lambda line: print(line, flush=True))
    return 0


def add_read_options(p: argparse.ArgumentParser) -> None:
    """The options that say what to read from a log: every verb that reads logs takes them."""
    hint = "" if p.prog.endswith(" inspect") else ": jointdiag inspect LOG prints the flags a log needs"
    g = p.add_argument_group(f"reading logs (what the robot logs; detected by default{hint})")
    g.add_argument("--joint-topic", action="append", metavar="TOPIC[,TOPIC...]|GLOB",
                   help="sensor_msgs/msg/JointState topic(s) of the arm(s), each diagnosed on its own; a glob "
                        "('/robot/*_follow/joint_states', * within one name level) or a comma list "
                        "(default: the log's only JointState topic, or its only one named joint_states)")
    g.add_argument("--reference-topic", "--command-topic", dest="reference_topic", action="append",
                   metavar="TOPIC|GLOB|none",
                   help="the reference of each arm, in the same order or as a glob whose * are filled from "
                        "--joint-topic's: a JointState (a leader arm, desired joint states; efforts = the "
                        "commanded torque) or a control_msgs/msg/JointTrajectoryControllerState; none for "
                        "none (default: /joint_command or ...desired_joint_states beside the arm's topic, or "
                        "the log's only controller state)")
    g.add_argument("--joint-names", metavar="A,B,...",
                   help="the joints to diagnose, in this order (default: all of each arm's; a gripper is not "
                        "an arm joint)")
    g.add_argument("--ground-truth-topic", default=replay.GROUND_TRUTH_TOPIC, metavar="TOPIC",
                   help="diagnostic_msgs/msg/DiagnosticArray ground truth (default: %(default)s)")
    g.add_argument("--time-source", choices=("log", "header"), default="log",
                   help="time stamps from the MCAP log time or the message headers (default: log)")


def read_options(args) -> dict:
    """The reader's options from the command line (only those that differ from the defaults), checked."""
    opts: dict = {}
    if args.joint_topic:
        opts["joint_topic"] = args.joint_topic
    if args.reference_topic:
        opts["reference_topic"] = None if [r.lower() for r in args.reference_topic] == ["none"] else args.reference_topic
    if args.joint_names:
        opts["joints"] = [j.strip() for j in args.joint_names.split(",") if j.strip()]
    if args.ground_truth_topic != replay.GROUND_TRUTH_TOPIC:
        opts["ground_truth_topic"] = args.ground_truth_topic or None
    if args.time_source != "log":
        opts["time_source"] = args.time_source
    replay.read_options(**opts)  # one line now for what cannot work, before any file is read
    return opts


def cmd_inspect(args) -> int:
    import json

    d = replay.describe_log(args.log, **read_options(args))
    print(json.dumps(d, indent=2) if args.json else replay.format_description(d))
    return 0


def _simulate_verb(verbs) -> None:
    p = verbs.add_parser("simulate", help="simulate runs into ros2 MCAP logs", formatter_class=_formatter,
                         description=textwrap.dedent("""\
        Simulate a planar arm under PD + gravity-compensation control with one of the paper's
        ten health states on one joint, and write one ros2 MCAP log per run into --out,
        named after its fault, e.g. F3-actuator-stuck-0007.mcap. With --randomize, the runs
        are spread over K randomly drawn arms (each log's metadata names its arm_id), and
        every arm gets --normal-runs extra normal runs to learn its normal behaviour from.

        Faults: """) + ", ".join(f"{f.id} {f.name}" for f in replay.FAULTS),
                         epilog=textwrap.dedent("""\
        examples:
          jointdiag simulate --out recordings/train --runs-per-fault 20
          jointdiag simulate --out recordings/test --faults F3,F8 --seed 7 --snr-db 0
          jointdiag simulate --out recordings/arm --joints 3 --fault-joint 2 --onset 20
          jointdiag simulate --out recordings/arms --randomize --runs-per-fault 8 --joints 3 --fault-joint random
          jointdiag simulate --out recordings/outside --randomize --outside 1.5 --seed 1000 --runs-per-fault 4"""))
    p.add_argument("--out", default="recordings/sim", metavar="DIR",
                   help="folder for the logs; an existing one is added to (default: recordings/sim)")
    _add_simulation_args(p)
    p.set_defaults(func=cmd_simulate)


def _inspect_verb(verbs) -> None:
    p = verbs.add_parser("inspect", help="what is in a log", formatter_class=_formatter,
                         description=textwrap.dedent("""\
        Show what a log holds: every topic with its type and true message count; each joint
        topic (JointState or JTC controller state) with its joints, rate and jitter, gaps,
        non-finite samples and what it leaves empty; leader arms and the followers they
        drive; the arms the reading options map, with their signals; the flags to pass to
        diagnose it; the ground truth and the metadata. LOG is an .mcap file or a rosbag2
        folder (metadata.yaml + .mcap). Without reading options it never fails on a valid log."""),
                         epilog=textwrap.dedent("""\
        examples:
          jointdiag inspect recordings/sim/F3-actuator-stuck-0000.mcap --json
          jointdiag inspect teleop.mcap        # prints e.g. --joint-topic .../arm_left_follow/joint_states ...
          jointdiag inspect teleop.mcap --joint-topic '/robot/*_follow/joint_states' \\
              --reference-topic '/robot/*_lead/joint_states' --joint-names waist,shoulder,elbow"""))
    p.add_argument("log", metavar="LOG")
    p.add_argument("--json", action="store_true", help="print one JSON object for scripts")
    add_read_options(p)
    p.set_defaults(func=cmd_inspect)


def _train_verb(verbs) -> None:
    p = verbs.add_parser("train", help="train a model on a folder of labelled logs", formatter_class=_formatter,
                         description=textwrap.dedent("""\
        Train a diagnoser on labelled logs (ours, or any with a ground-truth topic): cut them
        into windows, split by run (stratified by class, 7:2:1) or, as the paper did, by window,
        fit the model (Adam, L2, learning rate x 0.99 per epoch, early stopping on the
        validation split) and save one checkpoint file.

        Models: resnet (the paper's ResNet-1D), cnn (same depth, no shortcuts), lstm (2 layers),
        mlp (the paper's ANN), svm (RBF, scikit-learn)."""),
                         epilog=textwrap.dedent("""\
        examples:
          jointdiag simulate --out recordings/train --runs-per-fault 20
          jointdiag train recordings/train --model resnet --out recordings/resnet.pt
          jointdiag train recordings/train --model lstm --input fused --split window --out lstm.pt
          jointdiag train recordings/any-arm --signals position,velocity,effort,reference --out teleop.pt
            (a robot that logs a leader arm as reference but no controller command)"""))
    p.add_argument("data", nargs="+", metavar="DATA", help="folders, files or globs of .mcap logs")
    p.add_argument("--model", choices=MODEL_KINDS, default="resnet", help="(default: resnet)")
    p.add_argument("--out", required=True, metavar="MODEL", help="checkpoint file to write")
    p.add_argument("--input", choices=("multi", "fused"), default="multi",
                   help="multi-channel input or the paper's single fused channel (default: multi)")
    p.add_argument("--signals", metavar="S,S,...", default=None,
                   help="the signals your robot logs, of position,velocity,effort,reference,command: the model "
                        "reads only the channels they make, and refuses a log that lacks one (default: all five; "
                        "reference = the reference topic's positions and velocities, command = its efforts)")
    p.add_argument("--split", choices=("run", "window"), default="run",
                   help="keep each run on one side (default), or split windows at random as the paper")
    p.add_argument("--window", type=int, default=216, metavar="N", help="samples a window (default: 216)")
    p.add_argument("--stride", type=int, default=29, metavar="N", help="samples between windows (default: 29)")
    p.add_argument("--rate", type=float, default=None, metavar="HZ", help="resample logs to this rate (default: theirs)")
    p.add_argument("--epochs", type=int, default=40, metavar="N", help="at most this many epochs (default: 40)")
    p.add_argument("--batch-size", type=int, default=64, metavar="N", help="(default: 64)")
    p.add_argument("--lr", type=float, default=1e-3, metavar="LR", help="Adam learning rate (default: 0.001)")
    p.add_argument("--patience", type=int, default=6, metavar="N",
                   help="stop after N epochs without a better validation accuracy (default: 6)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the split and the training")
    add_read_options(p)
    p.set_defaults(func=cmd_train)


def _evaluate_verb(verbs) -> None:
    p = verbs.add_parser("evaluate", help="measure a model on labelled logs", formatter_class=_formatter,
                         description="Accuracy, per-class precision and recall and the confusion matrix of "
                                     "MODEL on the windows of DATA (windows straddling a fault onset are left out).",
                         epilog="examples:\n  jointdiag evaluate recordings/resnet.pt recordings/test --json\n"
                                "  jointdiag evaluate recordings/resnet.pt recordings/test --precision bf16")
    p.add_argument("model", metavar="MODEL")
    p.add_argument("data", nargs="+", metavar="DATA")
    p.add_argument("--json", action="store_true", help="print one JSON object for scripts")
    p.add_argument("--window", type=int, default=None, metavar="N", help="must match the model's, if given")
    p.add_argument("--stride", type=int, default=None, metavar="N", help="must match the model's, if given")
    p.add_argument("--precision", choices=PRECISIONS,
                   help="of the forward passes, to check a precision on your data before a batch uses it "
                        "(default: the model's)")
    add_read_options(p)
    p.set_defaults(func=cmd_evaluate)


def _calibrate_verb(verbs) -> None:
    p = verbs.add_parser("calibrate", help="fit a model's normal part to your robot from its normal logs",
                         formatter_class=_formatter, description=textwrap.dedent("""\
        Fit MODEL to the robot that recorded LOGS (normal operation; no labels needed): its
        torque model (the whole arm's inverse dynamics), the map from its command to what its
        effort sensor reads (another unit, such as a UR's motor current, or the gravity a Franka
        compensates by itself), the normalisation of the channels whose scale depends on the
        robot, and the health check with its false-alarm threshold. The network's weights are
        kept. Each log's first 70 % fits, its last 30 % sets the threshold; about two minutes of
        normal operation is the least that works. Writes a checkpoint that every verb takes like
        any model, recording the logs (and their sha256) it was fitted on and the range each
        joint moved over (replay and batch say how long a log moves beyond it, and where the
        reference leaves it the network's features raise no alarm: calibrate on logs that cover
        the robot's motions). A log whose ground truth or whose windows show a fault is
        refused."""),
                         epilog=textwrap.dedent("""\
        examples:
          jointdiag calibrate recordings/any-arm.pt robot/normal/*.mcap --out recordings/my-robot.pt
          jointdiag calibrate m.pt bag1 bag2 --out robot.pt --false-alarms-per-hour 1"""))
    p.add_argument("model", metavar="MODEL", help="a checkpoint from jointdiag train")
    p.add_argument("logs", nargs="+", metavar="LOGS", help="the robot's normal logs: files, folders or globs")
    p.add_argument("--out", required=True, metavar="ROBOT.pt", help="the calibrated checkpoint to write")
    p.add_argument("--false-alarms-per-hour", type=float, default=DEFAULT_FALSE_ALARMS_PER_HOUR, metavar="F",
                   help="fault windows a joint may show in an hour of normal operation (default: %(default)g)")
    add_read_options(p)
    p.set_defaults(func=cmd_calibrate)


def _bench_verb(verbs) -> None:
    p = verbs.add_parser("bench", help="reproduce the paper's comparison (Tables 3 and 4)", formatter_class=_formatter,
                         description=textwrap.dedent("""\
        Simulate a training pool and a test pool (another seed), then train SVM, ANN, CNN,
        LSTM and ResNet over several seeds and write: Table 3 (train and test accuracy, mean
        and std), Table 4 (best accuracy, epochs until stable, training time relative to the
        CNN, time to 99 % validation accuracy), split by run against the paper's split by
        window, multi-channel against the fused channel, accuracy against SNR (-5 to 20 dB)
        and inference speed, as Markdown, CSV and PNG. The full run takes about an hour on
        2 cores; --quick a small version in under 3 minutes.

        --transfer instead measures a model for any arm: trained on randomised arms, then
        calibrated on 10 normal runs of each held-out target arm and tested there, against
        the same model uncalibrated; with false alarms on long normal runs, faults outside
        the ten and detection delays of mid-run onsets (transfer.md)."""),
                         epilog=textwrap.dedent("""\
        examples:
          jointdiag bench --quick
          jointdiag bench --transfer --quick --out recordings/bench"""))
    p.add_argument("--quick", action="store_true", help="small data, few epochs: a smoke test of the whole bench")
    p.add_argument("--out", default="recordings/bench", metavar="DIR", help="(default: recordings/bench)")
    p.add_argument("--report", action="store_true",
                   help="write the tables from the trials finished so far (a bench resumes where it stopped)")
    p.add_argument("--transfer", action="store_true",
                   help="the transfer benchmark: train on randomised arms, calibrate to held-out arms (1, 3, 6 "
                        "joints; inside and outside the ranges), uncalibrated against calibrated")
    p.set_defaults(func=cmd_bench)


def _replay_verb(verbs) -> None:
    p = verbs.add_parser("replay", help="replay a log through a model into a Rerun recording",
                         formatter_class=_formatter, description=textwrap.dedent("""\
        Stream LOG window by window through MODEL, as a live system would see it, and send
        the signals, the per-window verdicts and class probabilities, fault events and the
        t-SNE maps of every residual block to one Rerun recording (recording id = the run's
        id, blueprint embedded). Without --save, --spawn or --serve it saves LOG's name with
        .rrd beside it."""), epilog=textwrap.dedent("""\
        examples:
          jointdiag replay recordings/demo/run/F6-sensor-offset-0000.mcap --model recordings/demo/resnet.pt
          jointdiag replay robot.mcap --model m.pt --joint-topic /arm/joint_states --speed 1 --spawn
          jointdiag replay run.mcap --model m.pt --serve --port 9876
          jointdiag replay teleop.mcap --model m.pt --joint-topic '/robot/*_follow/joint_states' \\
              --reference-topic '/robot/*_lead/joint_states' --joint-names waist,shoulder,elbow
          jointdiag replay ur_bag/ --model m.pt --reference-topic /scaled_joint_trajectory_controller/controller_state"""))
    p.add_argument("log", metavar="LOG")
    p.add_argument("--model", required=True, metavar="MODEL", help="checkpoint from jointdiag train or demo")
    p.add_argument("--save", metavar="OUT.rrd", help="write the recording to this file")
    p.add_argument("--spawn", action="store_true", help="open a Rerun viewer and stream into it")
    p.add_argument("--serve", action="store_true", help="serve the recording to a browser on 127.0.0.1")
    p.add_argument("--port", type=int, default=9876, metavar="P", help="gRPC port for --spawn/--serve (default: 9876)")
    p.add_argument("--web-port", type=int, default=9090, metavar="P", help="web viewer port for --serve (default: 9090)")
    p.add_argument("--speed", type=_speed, default=None, metavar="K|max",
                   help="replay at K times real time, or as fast as possible (default: max)")
    p.add_argument("--start", type=float, default=None, metavar="S", help="first window end, seconds from the start")
    p.add_argument("--end", type=float, default=None, metavar="S", help="last window end, seconds from the start")
    p.add_argument("--joint", metavar="NAME", help="replay this joint only (a model of a multi-joint arm reads "
                   "the whole arm, whose joints it judges together, and reports this one)")
    p.add_argument("--json", action="store_true", help="print the per-window verdicts and the summary as JSON")
    add_read_options(p)
    p.set_defaults(func=cmd_replay)


def _batch_verb(verbs) -> None:
    p = verbs.add_parser("batch", help="diagnose many logs into Parquet tables", formatter_class=_formatter,
                         description=textwrap.dedent("""\
        Diagnose every log in INPUTS (files, folders, globs) with MODEL and write
        OUT/windows.parquet (one row per window) and OUT/runs.parquet (one row per log: status,
        verdict per joint, first detection, ground truth and detection delay when known). A bad
        log becomes an error row (exit 2 if every log is one); an interrupted batch keeps what
        finished, and the same command again only does what is missing (keyed on each log's
        content, the model, the reading options and the precision)."""),
                         epilog=textwrap.dedent("""\
        examples:
          jointdiag batch recordings/fleet --model m.pt --out recordings/report --workers 2
          jointdiag batch 'bags/**/*.mcap' --model m.pt --out report --engine ray --ray-address auto
          jointdiag batch teleop/ --model m.pt --out report --joint-topic '/robot/*_follow/joint_states' \\
              --reference-topic '/robot/*_lead/joint_states'    # a run row per arm"""))
    p.add_argument("inputs", nargs="+", metavar="INPUTS")
    p.add_argument("--model", required=True, metavar="MODEL")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--rrd", action="store_true", help="also write one .rrd per log into OUT/rrd/")
    p.add_argument("--workers", type=int, default=1, metavar="N",
                   help="processes (or Ray actors), one core each (default: 1)")
    p.add_argument("--engine", choices=("local", "ray"), default="local",
                   help="local process pool, or Ray (pip install 'jointdiag[ray]') (default: local)")
    p.add_argument("--ray-address", metavar="ADDR", help="a running Ray cluster; default: a local Ray on 127.0.0.1")
    p.add_argument("--precision", choices=PRECISIONS, help="of the forward passes: bf16 ones are 2-3x faster on CPUs "
                   "with native bfloat16 (AVX512-BF16, AMX; several times slower on others) and name the same class "
                   "on all but ~0.02 %% of windows (default: the model's, fp32)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    add_read_options(p)
    p.set_defaults(func=cmd_batch)


def _demo_verb(verbs) -> None:
    p = verbs.add_parser("demo", help="the main job on built-in defaults: simulate, train, replay to demo.rrd",
                         formatter_class=_formatter, description=textwrap.dedent("""\
        Simulate a training set (10 faults x --runs-per-fault runs of 40 s), train a ResNet on
        it, simulate a fresh run that is normal until --onset and then has --fault, replay it
        and write OUT/demo.rrd. A second run reuses the simulated training set."""))
    p.add_argument("--out", default="recordings", metavar="DIR", help="(default: recordings)")
    p.add_argument("--fault", default="F6", metavar="ID", help="fault of the replayed run (default: F6 sensor offset)")
    p.add_argument("--onset", type=float, default=20.0, metavar="S", help="when it starts (default: 20 s)")
    p.add_argument("--runs-per-fault", type=int, default=16, metavar="N", help="(default: 16)")
    p.add_argument("--epochs", type=int, default=12, metavar="N", help="(default: 12)")
    p.add_argument("--seed", type=int, default=0, metavar="S")
    p.set_defaults(func=cmd_demo)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="jointdiag", formatter_class=_formatter, description=textwrap.dedent("""\
        Robot joint fault diagnosis from logs (Pan, Qu & Peng, Sci. Rep. 2022).

        Simulate joint runs with the paper's ten health states into ros2 MCAP logs, replay
        logs through a 1-D ResNet, and inspect the verdicts in Rerun recordings."""),
        epilog="Run 'jointdiag VERB --help' for the options of each verb.")
    parser.add_argument("--version", action=_Version)
    verbs = parser.add_subparsers(dest="verb", metavar="VERB", parser_class=_Parser)
    _simulate_verb(verbs)
    _inspect_verb(verbs)
    _train_verb(verbs)
    _evaluate_verb(verbs)
    _calibrate_verb(verbs)
    _bench_verb(verbs)
    _replay_verb(verbs)
    _batch_verb(verbs)
    _demo_verb(verbs)
    return parser


def main(argv: list[str] | None = None) -> int:
    # numpy's BLAS on one thread: its calls here are small (the health check, the robot model), and its
    # idle threads spin beside torch's on the same cores: the health check doubled replay time with them.
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2

    def one_line(message, category, filename, lineno, file=None, line=None):  # no source line, no path
        print(f"jointdiag {args.verb}: warning: {message}", file=sys.stderr)

    warnings.showwarning = one_line
    try:
        return args.func(args)
    except JointDiagError as err:
        print(f"jointdiag {args.verb}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"jointdiag {args.verb}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `jointdiag inspect LOG --json | head`: the reader has what it wanted
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error at exit
        return 141  # as a process ended by SIGPIPE


if __name__ == "__main__":
    sys.exit(main())
