"""Names in jointdiag's run logs: what the simulator writes and what the reader looks for by default."""

JOINT_STATES_TOPIC = "/joint_states"  # sensor_msgs/msg/JointState: sensor readings and delivered torque
COMMAND_TOPIC = "/joint_command"  # sensor_msgs/msg/JointState: reference, reference velocity, torque command
GROUND_TRUTH_TOPIC = "/jointdiag/ground_truth"  # diagnostic_msgs/msg/DiagnosticArray: the true health
RUN_METADATA = "jointdiag.run"  # MCAP metadata record: every simulation parameter and the seed

# The two kinds of joint data the reader maps (see replay/decode.py).
JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
JTC_STATE_TYPE = "control_msgs/msg/JointTrajectoryControllerState"


def type_key(schema_name: str) -> str:
    """``pkg/msg/Type`` and ``pkg/Type`` (ROS 1 style) name one type."""
    return schema_name.replace("/msg/", "/")
