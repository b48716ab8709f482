"""jointdiag's log side: the fault catalogue, the simulator, MCAP in and out, windows and the replay engine.

The flow, one direction: ``sim`` writes run logs; ``read_joint_log`` reads them (or a robot's bag)
into a :class:`JointLog`; ``resample`` puts it on a uniform grid; ``window_log`` cuts windows;
``build_windows`` does that for a folder of logs (cached) and ``split`` divides it; ``stream_windows``
yields windows as a live system would see them. Everything a user or ``diagnose`` calls is here;
``replay`` never imports ``diagnose``.
"""

from .dataset import (DEFAULT_SPLIT, DEFAULT_STRIDE, DEFAULT_WINDOW, WindowSet, build_windows, default_cache_dir,
                      run_class_of, split, split_by_run, split_by_window)
from .errors import (ConfigError, CorruptLogError, JointDiagError, LogError, MissingJointError, MissingTopicError,
                     NotMcapError, TooShortError)
from .faults import (CLASS_LABELS, FAULT_IDS, FAULTS, N_CLASSES, NORMAL, NORMAL_CLASS, UNKNOWN_CLASS, VERDICT_IDS,
                     VERDICT_LABELS, Fault, class_index, class_of, custom_fault, fault_catalog, get_fault, parse_faults)
from .files import atomic_output, atomic_path, file_hash, find_logs, prepare_out_dir
from .inspect_log import describe_log, format_description
from .joint_log import GroundTruthEvent, JointLog, TruncatedLogWarning, read_joint_log
from .sim.arms import TORQUE_FLOOR_NM, TORQUE_MARGIN, ArmRanges, DrawnArm, draw_arms, torque_limits_for
from .sim.dynamics import ArmParams, PlanarArm
from .sim.folder import RANDOM_JOINT, SimulationSummary, next_indices, random_fault_joint, simulate_folder
from .sim.runlog import config_from_metadata, run_metadata, write_run_log
from .sim.simulate import RunSpec, SimulatedRuns, SimulationConfig, run_seed, simulate_runs
from .stream import WindowStep, stream_windows
from .topics import COMMAND_TOPIC, GROUND_TRUTH_TOPIC, JOINT_STATES_TOPIC, RUN_METADATA
from .version import __version__
from .windows import (FUSED_A, FUSED_B, FUSED_CHANNELS, GAP_PERIODS, INPUTS, MULTI_CHANNELS, LogWindows, Resampled,
                      fused_signal, input_channels, resample, sliding_windows, window_log)

__all__ = [
    # faults and classes
    "FAULTS", "FAULT_IDS", "CLASS_LABELS", "N_CLASSES", "NORMAL", "NORMAL_CLASS", "UNKNOWN_CLASS", "VERDICT_IDS",
    "VERDICT_LABELS", "Fault", "class_index",
    "class_of", "custom_fault", "fault_catalog", "get_fault", "parse_faults",
    # errors
    "ConfigError", "CorruptLogError", "JointDiagError", "LogError", "MissingJointError", "MissingTopicError",
    "NotMcapError", "TooShortError",
    # simulation
    "ArmParams", "PlanarArm", "RunSpec", "SimulatedRuns", "SimulationConfig", "run_seed", "simulate_runs",
    "SimulationSummary", "next_indices", "simulate_folder", "config_from_metadata", "run_metadata", "write_run_log",
    "ArmRanges", "DrawnArm", "draw_arms", "torque_limits_for", "TORQUE_FLOOR_NM", "TORQUE_MARGIN", "RANDOM_JOINT",
    "random_fault_joint",
    # log names
    "COMMAND_TOPIC", "GROUND_TRUTH_TOPIC", "JOINT_STATES_TOPIC", "RUN_METADATA", "__version__",
    # reading
    "GroundTruthEvent", "JointLog", "TruncatedLogWarning", "read_joint_log", "describe_log", "format_description",
    # windows
    "FUSED_A", "FUSED_B", "FUSED_CHANNELS", "GAP_PERIODS", "INPUTS", "MULTI_CHANNELS", "LogWindows", "Resampled",
    "fused_signal", "input_channels", "resample", "sliding_windows", "window_log",
    "WindowStep", "stream_windows",
    # data sets
    "DEFAULT_SPLIT", "DEFAULT_STRIDE", "DEFAULT_WINDOW", "WindowSet", "build_windows", "default_cache_dir",
    "run_class_of", "split",
    "split_by_run", "split_by_window",
    # files
    "atomic_output", "atomic_path", "file_hash", "find_logs", "prepare_out_dir",
]
