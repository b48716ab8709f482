"""The installed jointdiag version: written into logs and checkpoints, part of cache keys."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("jointdiag")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0"
