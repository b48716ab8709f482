"""ROS 2 message definitions (ros2msg text, dependencies appended as rosbag2 writes them)."""

from __future__ import annotations

_SEP = "=" * 80

TIME = "int32 sec\nuint32 nanosec\n"
HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"


def _with_deps(main: str, *deps: tuple[str, str]) -> str:
    return main + "".join(f"\n{_SEP}\nMSG: {name}\n{text}" for name, text in deps)


JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
JOINT_STATE = _with_deps(
    "std_msgs/Header header\n\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n",
    ("std_msgs/Header", HEADER),
    ("builtin_interfaces/Time", TIME),
)

DIAGNOSTIC_ARRAY_TYPE = "diagnostic_msgs/msg/DiagnosticArray"
DIAGNOSTIC_ARRAY = _with_deps(
    "std_msgs/Header header\nDiagnosticStatus[] status\n",
    ("diagnostic_msgs/DiagnosticStatus",
     "byte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\nbyte level\nstring name\nstring message\n"
     "string hardware_id\nKeyValue[] values\n"),
    ("diagnostic_msgs/KeyValue", "string key\nstring value\n"),
    ("std_msgs/Header", HEADER),
    ("builtin_interfaces/Time", TIME),
)
