"""The sweep's journal (append-only JSON lines, fsynced), its row checks, atomic (and write-if-changed) file
writes and the folder lock.

A journal row is trusted for a resume only if :func:`check_row` finds nothing wrong with it: its key is the
planned episode's (which covers the package version and controller backend), its env, policy, parameters,
episode and seed are that episode's, and every column has the type the table expects (``is_success`` a
flag, ``steps`` an integer, metrics numbers, ``error`` text or null). A row that fails is reported with its
line number and the episode runs again.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from impedance_gym.evaluation.episodes import InvalidConfigError
from impedance_gym.evaluation.sweep.episode import _column_value
from impedance_gym.evaluation.sweep.grid import SweepTask, _canonical, _canonical_json, _is_number

JOURNAL = "journal.jsonl"
# column -> what it must hold when the row has no error (absent or null is fine; NaN is a number)
_FLAGS = ("is_success", "torque_saturated", "unstable")
_INTEGERS = ("steps",)
_NUMBERS = ("time_to_success", "peak_force", "max_torque_ratio", "energy", "return", "env_stiffness")


def _describe(value: Any) -> str:
    text = repr(value)
    return f"{text[:40]}... ({type(value).__name__})" if len(text) > 40 else f"{text} ({type(value).__name__})"


def _same(a: Any, b: Any) -> bool:
    return _canonical_json(_canonical(a)) == _canonical_json(_canonical(b))


def check_row(row: dict[str, Any], task: SweepTask) -> str | None:
    """Why the journal row ``row`` cannot stand for the planned episode ``task`` (None: it can)."""
    for column, expected in (("env_id", task.env_id), ("policy", task.policy)):
        if row.get(column) != expected:
            return f"{column!r} is {_describe(row.get(column))}, the planned episode has {expected!r}"
    for column, expected in (("episode", task.episode), ("seed", task.seed)):
        value = row.get(column)
        if not (isinstance(value, int) and not isinstance(value, bool) and value == expected):
            return f"{column!r} is {_describe(value)}, the planned episode has {expected!r}"
    for name, value in task.params.items():
        if name not in row or not _same(row[name], _column_value(value)):
            return f"parameter {name!r} is {_describe(row.get(name))}, the planned episode has {value!r}"
    error = row.get("error")
    if error is not None:
        return None if isinstance(error, str) else f"'error' is {_describe(error)}, expected text or null"
    if not isinstance(row.get("is_success"), bool):
        return f"'is_success' is {_describe(row.get('is_success'))}, expected true or false"
    fixed = {"key", "env_id", "policy", "episode", "seed", "error", *task.params}
    for column, value in row.items():
        if column in fixed or value is None:
            continue
        if column in _FLAGS:
            ok, want = isinstance(value, bool), "true or false"
        elif column in _INTEGERS:
            ok, want = isinstance(value, int) and not isinstance(value, bool) and value >= 0, "an integer >= 0"
        elif column in _NUMBERS:
            ok, want = _is_number(value), "a number"
        else:  # task metrics (info entries at the last step, their maxima) are numbers or flags
            ok, want = _is_number(value) or isinstance(value, bool), "a number or a flag"
        if not ok:
            return f"{column!r} is {_describe(value)}, expected {want}"
    return None


class Journal:
    """Append-only JSON-lines file of finished rows; each append is flushed and fsynced."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._fh = None
        self.lines: dict[str, int] = {}  # key -> line number (1-based) of the row read() returned

    def read(self) -> dict[str, dict[str, Any]]:
        """Finished rows by key (the last one wins); a torn or corrupt line is skipped."""
        rows: dict[str, dict[str, Any]] = {}
        self.lines = {}
        if not self.path.exists():
            return rows
        with self.path.open("rb") as fh:
            for number, line in enumerate(fh, start=1):
                try:
                    row = json.loads(line)
                except (json.JSONDecodeError, UnicodeDecodeError, RecursionError):
                    continue
                if isinstance(row, dict) and isinstance(row.get("key"), str):
                    rows[row["key"]] = row
                    self.lines[row["key"]] = number
        return rows

    def append(self, row: dict[str, Any]) -> None:
        if self._fh is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            torn = self.path.exists() and self.path.stat().st_size > 0 and not self._ends_with_newline()
            self._fh = self.path.open("ab")
            if torn:  # a kill mid-write left half a line: end it so the next row starts on its own line
                self._fh.write(b"\n")
        self._fh.write((json.dumps(row, default=_json_default, allow_nan=True) + "\n").encode())
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def _ends_with_newline(self) -> bool:
        with self.path.open("rb") as fh:
            fh.seek(-1, os.SEEK_END)
            return fh.read(1) == b"\n"

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def atomic_write(path: Path, write: Callable[[Path], None]) -> Path:
    """``write(tmp)`` to a temporary file next to ``path``, fsync it, then ``os.replace`` it onto ``path``."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp-{os.getpid()}{path.suffix}")
    try:
        write(tmp)
        with tmp.open("rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def write_if_changed(path: Path, data: bytes | str) -> bool:
    """Write ``data`` to ``path`` (atomically) unless the file already holds exactly these bytes.

    Returns whether it wrote. A rerun that computes the same output leaves the file untouched (bytes and
    modification time), so regenerated results that did not change do not show up in ``git status``."""
    path = Path(path)
    data = data.encode() if isinstance(data, str) else bytes(data)
    if path.is_file() and not path.is_symlink() and path.stat().st_size == len(data) and path.read_bytes() == data:
        return False
    atomic_write(path, lambda p: p.write_bytes(data))
    return True


def _lock_dir(out: Path):
    """An exclusive lock on ``out`` (POSIX): two sweeps writing one journal would interleave their rows."""
    fh = (out / ".sweep.lock").open("a")
    try:
        import fcntl
    except ImportError:  # Windows: no lock
        return fh
    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.close()
        raise InvalidConfigError(f"another sweep is running in {out} (it holds {out / '.sweep.lock'})") from None
    return fh
