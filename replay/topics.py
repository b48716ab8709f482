"""Names in jointdiag's run logs: what the simulator writes and what the reader looks for by default."""

JOINT_STATES_TOPIC = "/joint_states"  # sensor_msgs/msg/JointState: sensor readings and delivered torque
COMMAND_TOPIC = "/joint_command"  # sensor_msgs/msg/JointState: reference, reference velocity, torque command
GROUND_TRUTH_TOPIC = "/jointdiag/ground_truth"  # diagnostic_msgs/msg/DiagnosticArray: the true health
RUN_METADATA = "jointdiag.run"  # MCAP metadata record: every simulation parameter and the seed
