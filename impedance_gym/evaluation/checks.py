"""Checks made before any episode runs: output paths that can be written, sizes within stated limits.

A bad ``--out`` (a directory where a file is meant, a file where a folder is meant, an unwritable place,
``/proc/version``, an empty string) or an oversized request fails at once with a message naming the
argument, instead of after every episode has run. Each check raises
:class:`~impedance_gym.evaluation.episodes.InvalidConfigError`; the CLI turns it into an argparse error
(exit code 2).

Limits (refused above, so that a typo cannot allocate gigabytes or start hundreds of processes):

* :data:`MAX_EPISODES`: episodes of one ``evaluate`` run, and planned episodes (rows) of one sweep;
* :data:`MAX_VALUES`: values of one swept parameter (``--num``, ``--values``);
* :data:`MAX_WORKERS`: parallel worker processes (more than the CPUs only warns).
"""

from __future__ import annotations

import operator
import os
import sys
import tempfile
from pathlib import Path

from impedance_gym.evaluation.episodes import InvalidConfigError

MAX_EPISODES = 100_000
MAX_VALUES = 1_000
MAX_WORKERS = 256


_WARNED: set[str] = set()


def warn(message: str) -> None:
    """A warning on stderr, where the CLI's messages go (the command goes on); each message once per process."""
    if message not in _WARNED:
        _WARNED.add(message)
        print(f"impedance-gym: warning: {message}", file=sys.stderr, flush=True)


def cpu_count() -> int:
    """CPUs this process may run on (the affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except AttributeError:  # macOS, Windows
        return os.cpu_count() or 1


def _nearest_existing(path: Path) -> Path:
    path = path.absolute()
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def _probe_dir(directory: Path, what: str) -> None:
    """``directory`` exists: create and delete a temporary file in it (the only exact writability test)."""
    try:
        with tempfile.TemporaryFile(dir=directory):
            pass
    except OSError as exc:
        raise InvalidConfigError(f"{what}: cannot write in {str(directory)!r} ({exc.strerror or exc})") from None


def _probe_missing_dir(directory: Path, what: str) -> None:
    """``directory`` does not exist yet: its nearest existing ancestor must be a folder we may write in."""
    ancestor = _nearest_existing(directory)
    if not ancestor.is_dir():
        raise InvalidConfigError(f"{what}: {str(ancestor)!r} is not a directory")
    _probe_dir(ancestor, what)


def check_output_dir(path: str | os.PathLike, what: str = "--out") -> Path:
    """A folder the command may create (if missing) and write files in; nothing is created here."""
    if not str(path).strip():
        raise InvalidConfigError(f"{what} must name a folder, got {str(path)!r}")
    out = Path(path)
    if out.exists():
        if not out.is_dir():
            raise InvalidConfigError(f"{what}: {str(out)!r} exists and is not a directory")
        _probe_dir(out, what)
    else:
        _probe_missing_dir(out, what)
    return out


def check_output_file(path: str | os.PathLike, what: str = "--out") -> Path:
    """A regular file the command may create or overwrite (its folder is created when it is written)."""
    if not str(path).strip():
        raise InvalidConfigError(f"{what} must name a file, got {str(path)!r}")
    out = Path(path)
    if out.is_dir():
        raise InvalidConfigError(f"{what}: {str(out)!r} is a directory, not a file")
    if out.exists():
        if not out.is_file():
            raise InvalidConfigError(f"{what}: {str(out)!r} is not a regular file")
        try:  # append mode: neither truncates nor changes the file
            with out.open("ab"):
                pass
        except OSError as exc:
            raise InvalidConfigError(f"{what}: cannot write {str(out)!r} ({exc.strerror or exc})") from None
    parent = out.parent
    if parent.exists():
        if not parent.is_dir():
            raise InvalidConfigError(f"{what}: {str(parent)!r} is not a directory")
        _probe_dir(parent, what)
    else:
        _probe_missing_dir(parent, what)
    return out


def check_count(value: int, what: str, high: int, low: int = 1) -> int:
    """An integer in ``[low, high]`` (bools and non-integers refused)."""
    try:
        if isinstance(value, bool):
            raise TypeError
        value = operator.index(value)
    except TypeError:
        raise InvalidConfigError(f"{what} must be an integer, got {value!r}") from None
    if not low <= value <= high:
        raise InvalidConfigError(f"{what} must be between {low} and {high:,}, got {value:,}")
    return value
