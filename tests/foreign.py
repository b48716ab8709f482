"""Logs written the way other tools write them: the independent mcap_ros2 writer, one dict per message."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from mcap_ros2.writer import Writer

from replay.mcap import msgdefs

STRING_SCHEMA = "string data\n"


def write_foreign_log(path: Path, t_ns: np.ndarray, names_per_msg, position, velocity, effort,
                      header_offset_ns: int = 0, extra_topics: bool = True, chunk_size: int = 64 * 1024,
                      frame_id: str = "base_link") -> None:
    """JointState on /joint_states with per-message joint lists; values are lists per message."""
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=chunk_size)
        js = w.register_msgdef(msgdefs.JOINT_STATE_TYPE, msgdefs.JOINT_STATE)
        text = w.register_msgdef("std_msgs/msg/String", STRING_SCHEMA) if extra_topics else None
        for i, t in enumerate(t_ns):
            stamp = int(t) + header_offset_ns
            w.write_message("/joint_states", js, {
                "header": {"stamp": {"sec": stamp // 10**9, "nanosec": stamp % 10**9}, "frame_id": frame_id},
                "name": list(names_per_msg[i]), "position": list(position[i]), "velocity": list(velocity[i]),
                "effort": list(effort[i])}, log_time=int(t), publish_time=int(t))
            if extra_topics and i % 7 == 0:
                w.write_message("/rosout_text", text, {"data": f"tick {i}"}, log_time=int(t), publish_time=int(t))
        w.finish()
