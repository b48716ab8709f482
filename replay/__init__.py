"""jointdiag's log side: the fault catalogue, the simulator, MCAP in and out, windows and the replay engine.

The flow, one direction: ``sim`` writes run logs; ``read_arm_logs`` reads them (or a robot's bag)
into a :class:`JointLog` per arm (``read_joint_log``: the one arm); ``resample`` puts it on a uniform grid; ``window_log`` cuts windows;
``build_windows`` does that for a folder of logs (cached) and ``split`` divides it; ``stream_windows``
yields windows as a live system would see them. Everything a user or ``diagnose`` calls is here;
``replay`` never imports ``diagnose``.
"""

from .dataset import (DEFAULT_SPLIT, DEFAULT_STRIDE, DEFAULT_WINDOW, WindowSet, build_windows, default_cache_dir,
                      split, split_by_run, split_by_window)
from .errors import (AmbiguousTopicError, ChangingJointsError, ConfigError, CorruptLogError, JointDiagError, LogError,
                     MissingJointError, MissingTopicError, NotMcapError, TooShortError, TopicTypeError)
from .faults import (CLASS_LABELS, FAULT_IDS, FAULTS, N_CLASSES, NORMAL, NORMAL_CLASS, Fault, class_index, class_of,
                     custom_fault, fault_catalog, get_fault, parse_faults)
from .files import atomic_output, atomic_path, file_hash, find_logs, prepare_out_dir
from .inspect_log import describe_log, format_description
from .joint_log import SIGNALS, GroundTruthEvent, JointLog, TruncatedLogWarning, read_arm_logs, read_joint_log
from .mapping import AUTO, OPTION_NAMES, ReadOptions, arm_name, read_options
from .sim.dynamics import ArmParams, PlanarArm
from .sim.folder import SimulationSummary, next_indices, simulate_folder
from .sim.runlog import config_from_metadata, run_metadata, write_run_log
from .sim.simulate import RunSpec, SimulatedRuns, SimulationConfig, run_seed, simulate_runs
from .stream import WindowStep, stream_windows
from .timing import GAP_PERIODS
from .topics import COMMAND_TOPIC, GROUND_TRUTH_TOPIC, JOINT_STATE_TYPE, JOINT_STATES_TOPIC, JTC_STATE_TYPE, RUN_METADATA
from .version import __version__
from .windows import (CHANNEL_SIGNALS, FUSED_A, FUSED_B, FUSED_CHANNELS, INPUTS, MULTI_CHANNELS, LogWindows, Resampled,
                      fused_signal, input_channels, needed_signals, require_signals, resample, sliding_windows,
                      window_log)

__all__ = [
    # faults and classes
    "FAULTS", "FAULT_IDS", "CLASS_LABELS", "N_CLASSES", "NORMAL", "NORMAL_CLASS", "Fault", "class_index",
    "class_of", "custom_fault", "fault_catalog", "get_fault", "parse_faults",
    # errors
    "AmbiguousTopicError", "ChangingJointsError", "ConfigError", "CorruptLogError", "JointDiagError", "LogError",
    "MissingJointError", "MissingTopicError", "NotMcapError", "TooShortError", "TopicTypeError",
    # simulation
    "ArmParams", "PlanarArm", "RunSpec", "SimulatedRuns", "SimulationConfig", "run_seed", "simulate_runs",
    "SimulationSummary", "next_indices", "simulate_folder", "config_from_metadata", "run_metadata", "write_run_log",
    # log names
    "COMMAND_TOPIC", "GROUND_TRUTH_TOPIC", "JOINT_STATES_TOPIC", "JOINT_STATE_TYPE", "JTC_STATE_TYPE", "RUN_METADATA",
    "__version__",
    # reading
    "SIGNALS", "GroundTruthEvent", "JointLog", "TruncatedLogWarning", "read_arm_logs", "read_joint_log",
    "AUTO", "OPTION_NAMES", "ReadOptions", "arm_name", "read_options", "describe_log", "format_description",
    # windows
    "CHANNEL_SIGNALS", "FUSED_A", "FUSED_B", "FUSED_CHANNELS", "GAP_PERIODS", "INPUTS", "MULTI_CHANNELS", "LogWindows",
    "Resampled", "fused_signal", "input_channels", "needed_signals", "require_signals", "resample", "sliding_windows",
    "window_log",
    "WindowStep", "stream_windows",
    # data sets
    "DEFAULT_SPLIT", "DEFAULT_STRIDE", "DEFAULT_WINDOW", "WindowSet", "build_windows", "default_cache_dir", "split",
    "split_by_run", "split_by_window",
    # files
    "atomic_output", "atomic_path", "file_hash", "find_logs", "prepare_out_dir",
]
