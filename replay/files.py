"""Files: which logs a command names, their content hashes, and writing that never leaves half a file."""

from __future__ import annotations

import glob
import hashlib
import os
from contextlib import contextmanager
from pathlib import Path

from .errors import ConfigError, LogError


@contextmanager
def atomic_path(path: str | Path):
    """Yield a temporary path beside ``path``; rename it into place only if the block succeeds."""
    path = Path(path)
    tmp = _new_file_beside(path)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _new_file_beside(path: Path) -> Path:
    """An empty file of a fresh name beside ``path``, with the mode the umask gives any new file (``mkstemp``'s
    is private: a model or a table on a shared disk must be readable by the others who use it)."""
    while True:
        tmp = path.with_name(f".{path.name}.{os.urandom(4).hex()}.part")
        try:
            os.close(os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666))
            return tmp
        except FileExistsError:
            continue


@contextmanager
def atomic_output(path: str | Path, mode: str = "wb"):
    """Yield a file open beside ``path``; rename it into place only if the block succeeds."""
    with atomic_path(path) as tmp, open(tmp, mode) as f:
        yield f


def prepare_out_dir(out_dir: str | Path) -> Path:
    """Create ``out_dir`` if needed and check it is a writable folder."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ConfigError("is a file, not a folder", out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".jointdiag-write-test"
        probe.touch()
        probe.unlink()
    except OSError as err:
        raise ConfigError(f"cannot write here ({err.strerror or err})", out) from None
    return out


def prepare_out_file(path: str | Path, what: str = "a file name") -> Path:
    """Check, before the work, that ``path`` can be written as a file: not a folder, in a writable folder
    (created if needed); else one clear line."""
    out = Path(path)
    if out.is_dir():
        raise ConfigError(f"is a folder; give {what}", out)
    prepare_out_dir(out.parent)
    return out


def file_hash(path: str | Path) -> str:
    """sha256 of a file's content (of every file, in order, for a rosbag2 folder)."""
    path = Path(path)
    h = hashlib.sha256()
    files = sorted(path.glob("*")) if path.is_dir() else [path]
    for f in files:
        if f.is_file():
            with open(f, "rb") as fh:
                for block in iter(lambda: fh.read(1 << 22), b""):
                    h.update(block)
    return h.hexdigest()


def find_logs(inputs) -> list[Path]:
    """The logs named by files, folders (their .mcap files and rosbag2 sub-folders) and globs."""
    return [Path(p) for p in find_log_paths(inputs)]


def find_log_paths(inputs) -> list[str]:
    """:func:`find_logs` as strings, in the same order. For many logs: a list of Paths held at once
    interns every file name and grows the interpreter's table of interned strings for good (with
    the other Path objects ~0.2 kB a log, measured at 10,000 logs), so a folder is listed with
    ``os.scandir`` and no Path per log."""
    out: list[str] = []
    for item in [inputs] if isinstance(inputs, (str, Path)) else inputs:
        p = Path(item)
        if _is_bag(str(p)):
            out.append(str(p))
        elif p.is_dir():
            with os.scandir(p) as entries:
                out += [e.path for e in entries if (e.name.endswith(".mcap") and not e.is_dir()) or
                        (e.is_dir() and _is_bag(e.path))]
        elif p.exists():
            out.append(str(p))
        elif any(ch in str(item) for ch in "*?["):
            out += [str(Path(g)) for g in glob.iglob(str(item), recursive=True, include_hidden=True)
                    if not os.path.isdir(g) or _is_bag(g)]  # a folder is a log only as a rosbag2 bag
        else:
            raise LogError("no such file or folder", p)
    return sorted(dict.fromkeys(out), key=lambda s: s.replace(os.sep, "\0"))  # Path order: part by part


def _is_bag(path: str) -> bool:
    """A rosbag2 folder."""
    return os.path.isfile(os.path.join(path, "metadata.yaml"))
