"""jointdiag's log side: the fault catalogue, the arm model and simulator, MCAP in and out,
windows and the replay engine. It never imports ``diagnose``."""

from .dynamics import ArmParams, PlanarArm
from .errors import (ConfigError, CorruptLogError, JointDiagError, LogError, MissingJointError,
                     MissingTopicError, NotMcapError, TooShortError)
from .faults import FAULT_IDS, FAULTS, NORMAL, Fault, class_index, custom_fault, fault_catalog, get_fault, parse_faults
from .runlog import (COMMAND_TOPIC, GROUND_TRUTH_TOPIC, JOINT_STATES_TOPIC, RUN_METADATA, __version__,
                     config_from_metadata, run_metadata, write_run_log)
from .simulate import RunSpec, SimulatedRuns, SimulationConfig, run_seed, simulate_runs

__all__ = [
    "ArmParams", "PlanarArm", "ConfigError", "CorruptLogError", "JointDiagError", "LogError",
    "MissingJointError", "MissingTopicError", "NotMcapError", "TooShortError", "FAULT_IDS", "FAULTS",
    "NORMAL", "Fault", "class_index", "custom_fault", "fault_catalog", "get_fault", "parse_faults",
    "COMMAND_TOPIC", "GROUND_TRUTH_TOPIC", "JOINT_STATES_TOPIC", "RUN_METADATA", "__version__",
    "config_from_metadata", "run_metadata", "write_run_log", "RunSpec", "SimulatedRuns",
    "SimulationConfig", "run_seed", "simulate_runs",
]
