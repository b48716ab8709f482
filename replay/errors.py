"""The project's exceptions: every user-facing failure is one of these, with one clear line."""

from __future__ import annotations

from pathlib import Path


class JointDiagError(Exception):
    """Base class. ``str(err)`` is the one line the CLI prints (exit code 2)."""

    def __init__(self, message: str, path: str | Path | None = None):
        self.path = None if path is None else Path(path)
        message = " ".join(str(message).split())  # one line, even where a library's message (YAML's) has several
        super().__init__(f"{path}: {message}" if path is not None else message)


class LogWarning(UserWarning):
    """A log is read, with a note its user must see: the CLI prints it as one line, batch keeps it in the run's
    row (``message``)."""


class ConfigError(JointDiagError):
    """An argument or parameter is out of range or unknown."""


class LogError(JointDiagError):
    """A log file cannot be read: not MCAP, empty, corrupt, missing topics or joints."""


class NotMcapError(LogError):
    """The file does not start with the MCAP magic bytes."""


class CorruptLogError(LogError):
    """A record or chunk fails its CRC or cannot be parsed."""


class MissingTopicError(LogError):
    """The joint topic (or another requested topic) is not in the log."""


class MissingJointError(LogError):
    """A requested joint name is not in the log."""


class TooShortError(LogError):
    """The log holds fewer samples than one window."""


class TopicTypeError(LogError):
    """A topic named as joint data has another type (e.g. a camera_info topic as --joint-topic)."""


class AmbiguousTopicError(LogError):
    """Several topics could be the arm and no option says which."""


class ChangingJointsError(LogError):
    """A topic's joint set changes mid-log (not just the order or a subset per message)."""
