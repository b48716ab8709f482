"""jointdiag's log side: the fault catalogue, the simulator, MCAP in and out, windows and the replay engine.

The flow, one direction: ``sim`` writes run logs; ``read_arm_logs`` reads them (or a robot's bag)
into a :class:`JointLog` per arm (``read_joint_log``: the one arm); ``resample`` puts it on a uniform grid; ``window_log`` cuts windows;
``build_windows`` does that for a folder of logs (cached) and ``split`` divides it; ``stream_windows``
yields windows as a live system would see them. Everything a user or ``diagnose`` calls is here;
``replay`` never imports ``diagnose``.

The names below are imported from their modules when first used (PEP 562), so that a command
loads only what it uses: ``jointdiag --help`` needs the fault catalogue, not numpy, the MCAP
writer or the simulator.
"""

from __future__ import annotations

import importlib

_MODULES = {
    ".faults": ("BURST_GAP_S", "BURST_S", "CLASS_LABELS", "FAULT_IDS", "FAULTS", "N_CLASSES", "NORMAL",
                "NORMAL_CLASS", "NO_TRUTH", "NO_VERDICT", "NO_VERDICT_LABEL", "OTHER_FAULT", "OTHER_FAULT_ID",
                "OTHER_FAULT_LABEL", "UNKNOWN_CLASS", "VERDICT_IDS", "VERDICT_LABELS",
                "Fault", "class_index", "class_of", "custom_fault", "fault_catalog", "get_fault", "parse_faults",
                "truth_id", "truth_label", "verdict_id"),
    ".errors": ("AmbiguousTopicError", "ChangingJointsError", "ConfigError", "CorruptLogError", "JointDiagError",
                "LogError", "LogWarning", "MissingJointError", "MissingTopicError", "NotMcapError", "TooShortError",
                "TopicTypeError"),
    ".sim.dynamics": ("ArmParams", "PlanarArm"),
    ".sim.simulate": ("RunSpec", "SimulatedRuns", "SimulationConfig", "run_seed", "simulate_runs"),
    ".sim.arms": ("TORQUE_FLOOR_NM", "TORQUE_MARGIN", "ArmRanges", "DrawnArm", "draw_arms", "torque_limits_for"),
    ".sim.folder": ("ONSET_SPAN", "RANDOM_JOINT", "RANDOM_ONSET", "SimulationSummary", "next_indices",
                    "random_fault_joint", "random_onset", "simulate_folder"),
    ".sim.runlog": ("config_from_metadata", "run_metadata", "write_run_log"),
    ".topics": ("COMMAND_TOPIC", "GROUND_TRUTH_TOPIC", "JOINT_STATE_TYPE", "JOINT_STATES_TOPIC", "JTC_STATE_TYPE",
                "RUN_METADATA"),
    ".version": ("__version__",),
    ".joint_log": ("SIGNALS", "GroundTruthEvent", "JointLog", "TruncatedLogWarning", "read_arm_logs", "read_joint_log"),
    ".mapping": ("AUTO", "OPTION_NAMES", "ReadOptions", "arm_name", "is_gripper", "read_options"),
    ".timing": ("GAP_PERIODS",),
    ".inspect_log": ("describe_log", "format_description"),
    ".windows": ("CHANNEL_SIGNALS", "FUSED_A", "FUSED_B", "FUSED_CHANNELS", "INPUTS", "MULTI_CHANNELS", "LogWindows",
                 "ROBOT_SIGNALS", "Resampled", "dead_signals", "fused_signal", "input_channels", "multi_channels",
                 "needed_signals",
                 "require_signals", "resample", "robot_signals", "signal_set", "sliding_windows", "window_log"),
    ".stream": ("WindowStep", "stream_windows"),
    ".dataset": ("DEFAULT_SPLIT", "DEFAULT_STRIDE", "DEFAULT_WINDOW", "WindowSet", "build_windows",
                 "default_cache_dir", "run_class_of", "split", "split_by_run", "split_by_window"),
    ".files": ("atomic_output", "atomic_path", "file_hash", "find_log_paths", "find_logs", "prepare_out_dir",
               "prepare_out_file"),
}
_EXPORTS = {name: module for module, names in _MODULES.items() for name in names}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'replay' has no attribute {name!r}")
    value = getattr(importlib.import_module(_EXPORTS[name], __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return __all__
