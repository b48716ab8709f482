"""The ``jointdiag`` command line: one sub-command per verb, each with its own --help."""

from __future__ import annotations

import argparse
import sys
import textwrap

import replay
import replay.dataset_sim
from replay import ConfigError, JointDiagError


class _Parser(argparse.ArgumentParser):
    """argparse that reports a bad argument in one line (exit 2) instead of usage + error."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _formatter(prog):
    return argparse.RawDescriptionHelpFormatter(prog, max_help_position=32)


def _fault_joint(value: str) -> int:
    """``--fault-joint``: a 1-based joint number or a name like joint_2; returns the 0-based index."""
    text = value.strip()
    if text.startswith("joint_"):
        text = text[len("joint_"):]
    try:
        k = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a joint number (1, 2, ...) or name (joint_1), got {value!r}")
    if k < 1:
        raise argparse.ArgumentTypeError(f"joints are numbered from 1, got {value!r}")
    return k - 1


def _snr(value: str) -> float:
    try:
        return replay.runlog.check_snr(value)
    except ConfigError as err:
        raise argparse.ArgumentTypeError(str(err))


def _add_simulation_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("simulation")
    g.add_argument("--faults", default="all", metavar="all|F1,F3,...",
                   help="fault classes to simulate (default: all ten)")
    g.add_argument("--runs-per-fault", type=int, default=10, metavar="N", help="runs of each fault (default: 10)")
    g.add_argument("--duration", type=float, default=40.0, metavar="S", help="run length in seconds (default: 40)")
    g.add_argument("--rate", type=float, default=100.0, metavar="HZ", help="log rate in Hz (default: 100)")
    g.add_argument("--snr-db", type=_snr, default=10.0, metavar="DB",
                   help="signal-to-noise ratio of the recorded signals, in dB; inf for none (default: 10)")
    g.add_argument("--onset", type=float, default=0.0, metavar="S",
                   help="time the fault starts; 0 = the whole run is faulty, as in the paper (default: 0)")
    g.add_argument("--joints", type=int, default=1, metavar="N", help="links of the planar arm (default: 1)")
    g.add_argument("--fault-joint", type=_fault_joint, default=0, metavar="K",
                   help="joint that gets the fault, 1-based or a name like joint_2 (default: 1)")
    g.add_argument("--seed", type=int, default=0, metavar="S", help="seed; same arguments and seed give the same data")


def _simulation_config(args) -> replay.SimulationConfig:
    return replay.SimulationConfig(duration_s=args.duration, rate_hz=args.rate, snr_db=args.snr_db,
                                   joints=args.joints)


def cmd_simulate(args) -> int:
    from replay.dataset_sim import simulate_folder

    faults = replay.parse_faults(args.faults)
    config = _simulation_config(args)
    if args.fault_joint >= config.joints:
        raise ConfigError(f"--fault-joint {args.fault_joint + 1}: the arm has {config.joints} joint(s)")
    summary = simulate_folder(args.out, faults, args.runs_per_fault, config, onset_s=args.onset,
                              fault_joint=args.fault_joint, seed=args.seed)
    added = f" (the folder already held {summary.existing}; new runs are numbered after them)" if summary.existing else ""
    print(f"wrote {len(summary.files)} logs to {summary.out_dir}{added}: {len(faults)} fault(s) x "
          f"{args.runs_per_fault} run(s), {config.duration_s:g} s at {config.rate_hz:g} Hz, "
          f"SNR {config.snr_db:g} dB, {summary.samples:,} samples in {summary.seconds:.1f} s")
    return 0


def cmd_train(args) -> int:
    from replay.dataset import find_logs

    from .classifier import PAPER_NAMES, TrainConfig
    from .train import fit_on_windows, load_windows

    if not find_logs(args.data):
        raise ConfigError(f"{' '.join(args.data)}: holds no .mcap logs")
    ws = load_windows(args.data, args.input, args.window, args.stride, rate_hz=args.rate,
                      cache_dir=False if args.no_cache else None, **_read_options(args))
    cfg = TrainConfig(epochs=args.epochs, batch_size=args.batch_size, lr=args.lr, patience=args.patience,
                      seed=args.seed)
    result = fit_on_windows(ws, args.model, args.input, args.split, cfg)
    diag = result.diagnoser
    diag.save(args.out)
    hist = diag.classifier.history
    best = max(hist, key=lambda r: (r["val_acc"], -r["val_loss"]))
    m = diag.metrics
    test = f", test {100 * m['test']['accuracy']:.2f} % ({m['test']['windows']:,} windows)" if "test" in m else ""
    print(f"trained {PAPER_NAMES[args.model]} ({args.input} input, split by {args.split}) on "
          f"{len(result.train_idx):,} windows of {len(diag.data['files'])} runs in {result.seconds:.1f} s: "
          f"validation {100 * best['val_acc']:.2f} % at epoch {best['epoch']} of {len(hist)}{test}; "
          f"saved {args.out} ({diag.identity})")
    return 0


def cmd_evaluate(args) -> int:
    import json

    from .checkpoint import Diagnoser
    from .metrics import evaluate_predictions, format_metrics
    from .train import load_windows

    diag = Diagnoser.load(args.model)
    diag.check_windows(args.window, args.stride, args.model)
    ws = load_windows(args.data, diag.input_name if diag.input_name in ("multi", "fused") else "multi",
                      diag.window, diag.stride, rate_hz=diag.rate_hz, **_read_options(args))
    if tuple(ws.channels) != tuple(diag.channels):
        raise ConfigError(f"the model reads channels {', '.join(diag.channels)}; the data gives {', '.join(ws.channels)}")
    m = evaluate_predictions(ws.y, diag.predict_proba(ws.x))
    m.update(model=str(args.model), identity=diag.identity, runs=len(ws.files))
    if args.json:
        print(json.dumps(m, indent=2))
    else:
        print(f"{args.model} ({diag.identity}) on {len(ws.files)} logs")
        print(format_metrics(m))
    return 0


def cmd_bench(args) -> int:
    from .bench import run_bench

    out = replay.dataset_sim.prepare_out_dir(args.out)
    t0 = __import__("time").perf_counter()
    md = run_bench(out, quick=args.quick)
    print(f"bench{' --quick' if args.quick else ''} done in {(__import__('time').perf_counter() - t0) / 60:.1f} min: "
          f"tables in {md}, CSV and PNG beside it")
    return 0


def cmd_demo(args) -> int:
    from replay.dataset_sim import simulate_folder

    config = replay.SimulationConfig()
    summary = simulate_folder(args.out, list(replay.FAULTS), 4, config, seed=args.seed)
    print(f"wrote {len(summary.files)} logs (10 faults x 4 runs, 40 s at 100 Hz, SNR 10 dB) to "
          f"{summary.out_dir} in {summary.seconds:.1f} s; look inside one with: "
          f"rerun mcap info {summary.files[0]}")
    return 0


def _add_read_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("reading logs (defaults match jointdiag's own; real bags may differ)")
    g.add_argument("--joint-topic", default=replay.JOINT_STATES_TOPIC, metavar="TOPIC",
                   help="sensor_msgs/msg/JointState topic (default: %(default)s)")
    g.add_argument("--command-topic", default=replay.COMMAND_TOPIC, metavar="TOPIC",
                   help="JointState topic of the reference and torque command (default: %(default)s)")
    g.add_argument("--ground-truth-topic", default=replay.GROUND_TRUTH_TOPIC, metavar="TOPIC",
                   help="diagnostic_msgs/msg/DiagnosticArray ground truth (default: %(default)s)")
    g.add_argument("--time-source", choices=("log", "header"), default="log",
                   help="time stamps from the MCAP log time or the message headers (default: log)")


def _read_options(args) -> dict:
    return {"joint_topic": args.joint_topic, "command_topic": args.command_topic,
            "ground_truth_topic": args.ground_truth_topic, "time_source": args.time_source}


def cmd_inspect(args) -> int:
    import json

    from replay.inspect_log import describe_log, format_description

    d = describe_log(args.log, **_read_options(args))
    print(json.dumps(d, indent=2) if args.json else format_description(d))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="jointdiag", formatter_class=_formatter, description=textwrap.dedent("""\
        Robot joint fault diagnosis from logs (Pan, Qu & Peng, Sci. Rep. 2022).

        Simulate joint runs with the paper's ten health states into ros2 MCAP logs, replay
        logs through a 1-D ResNet, and inspect the verdicts in Rerun recordings."""),
        epilog="Run 'jointdiag VERB --help' for the options of each verb.")
    parser.add_argument("--version", action="version", version=f"jointdiag {replay.__version__}")
    verbs = parser.add_subparsers(dest="verb", metavar="VERB", parser_class=_Parser)

    p = verbs.add_parser("simulate", help="simulate runs into ros2 MCAP logs", formatter_class=_formatter,
                         description=textwrap.dedent("""\
        Simulate a planar arm under PD + gravity-compensation control with one of the paper's
        ten health states on one joint, and write one ros2 MCAP log per run into --out,
        named after its fault, e.g. F3-actuator-stuck-0007.mcap.

        Faults: """) + ", ".join(f"{f.id} {f.name}" for f in replay.FAULTS),
                         epilog=textwrap.dedent("""\
        examples:
          jointdiag simulate --out recordings/train --runs-per-fault 20
          jointdiag simulate --out recordings/test --faults F3,F8 --seed 7 --snr-db 0
          jointdiag simulate --out recordings/arm --joints 3 --fault-joint 2 --onset 20"""))
    p.add_argument("--out", default="recordings/sim", metavar="DIR",
                   help="folder for the logs; an existing one is added to (default: recordings/sim)")
    _add_simulation_args(p)
    p.set_defaults(func=cmd_simulate)

    p = verbs.add_parser("inspect", help="what is in a log", formatter_class=_formatter,
                         description=textwrap.dedent("""\
        Show what a log holds: topics with types and message counts, joints, duration, rate
        and jitter, gaps, non-finite samples, the ground truth and the metadata. LOG is an
        .mcap file or a rosbag2 folder (metadata.yaml + .mcap)."""),
                         epilog="example:\n  jointdiag inspect recordings/sim/F3-actuator-stuck-0000.mcap --json")
    p.add_argument("log", metavar="LOG")
    p.add_argument("--json", action="store_true", help="print one JSON object for scripts")
    _add_read_args(p)
    p.set_defaults(func=cmd_inspect)

    from .classifier import MODEL_KINDS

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
          jointdiag train recordings/train --model lstm --input fused --split window --out lstm.pt"""))
    p.add_argument("data", nargs="+", metavar="DATA", help="folders, files or globs of .mcap logs")
    p.add_argument("--model", choices=MODEL_KINDS, default="resnet", help="(default: resnet)")
    p.add_argument("--out", required=True, metavar="MODEL", help="checkpoint file to write")
    p.add_argument("--input", choices=("multi", "fused"), default="multi",
                   help="multi-channel input or the paper's single fused channel (default: multi)")
    p.add_argument("--split", choices=("run", "window"), default="run",
                   help="keep each run on one side (default), or split windows at random as the paper")
    p.add_argument("--window", type=int, default=216, metavar="N", help="samples a window (default: 216)")
    p.add_argument("--stride", type=int, default=29, metavar="N", help="samples between windows (default: 29)")
    p.add_argument("--rate", type=float, default=None, metavar="HZ", help="resample logs to this rate (default: theirs)")
    p.add_argument("--epochs", type=int, default=40, metavar="N", help="at most this many epochs (default: 40)")
    p.add_argument("--batch-size", type=int, default=64, metavar="N", help="(default: 64)")
    p.add_argument("--lr", type=float, default=1e-3, metavar="LR", help="Adam learning rate (default: 0.001)")
    p.add_argument("--patience", type=int, default=8, metavar="N",
                   help="stop after N epochs without a better validation score (default: 8)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the split and the training")
    p.add_argument("--no-cache", action="store_true", help="decode the logs again instead of using the window cache")
    _add_read_args(p)
    p.set_defaults(func=cmd_train)

    p = verbs.add_parser("evaluate", help="measure a model on labelled logs", formatter_class=_formatter,
                         description="Accuracy, per-class precision and recall and the confusion matrix of "
                                     "MODEL on the windows of DATA (windows straddling a fault onset are left out).",
                         epilog="example:\n  jointdiag evaluate recordings/resnet.pt recordings/test --json")
    p.add_argument("model", metavar="MODEL")
    p.add_argument("data", nargs="+", metavar="DATA")
    p.add_argument("--json", action="store_true", help="print one JSON object for scripts")
    p.add_argument("--window", type=int, default=None, metavar="N", help="must match the model's, if given")
    p.add_argument("--stride", type=int, default=None, metavar="N", help="must match the model's, if given")
    _add_read_args(p)
    p.set_defaults(func=cmd_evaluate)

    p = verbs.add_parser("bench", help="reproduce the paper's comparison (Tables 3 and 4)", formatter_class=_formatter,
                         description=textwrap.dedent("""\
        Simulate a training pool and a test pool (another seed), then train SVM, ANN, CNN,
        LSTM and ResNet over several seeds and write: Table 3 (train and test accuracy, mean
        and std), Table 4 (best accuracy, epochs until stable, training time relative to the
        CNN, time to 99 % validation accuracy), split by run against the paper's split by
        window, multi-channel against the fused channel, accuracy against SNR (-5 to 20 dB)
        and inference speed, as Markdown, CSV and PNG. The full run takes about an hour on
        2 cores; --quick a small version in under 3 minutes."""))
    p.add_argument("--quick", action="store_true", help="small data, few epochs: a smoke test of the whole bench")
    p.add_argument("--out", default="recordings/bench", metavar="DIR", help="(default: recordings/bench)")
    p.set_defaults(func=cmd_bench)

    p = verbs.add_parser("demo", help="the main job on built-in defaults", formatter_class=_formatter,
                         description="Simulate a small data set (10 faults x 4 runs) into --out.")
    p.add_argument("--out", default="recordings/demo", metavar="DIR", help="(default: recordings/demo)")
    p.add_argument("--seed", type=int, default=0, metavar="S")
    p.set_defaults(func=cmd_demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return args.func(args)
    except JointDiagError as err:
        print(f"jointdiag {args.verb}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"jointdiag {args.verb}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
