"""The sweep's journal (append-only JSON lines, fsynced), atomic file writes and the output-folder lock."""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from impedance_gym.evaluation.episodes import InvalidConfigError

JOURNAL = "journal.jsonl"


class Journal:
    """Append-only JSON-lines file of finished rows; each append is flushed and fsynced."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._fh = None

    def read(self) -> dict[str, dict[str, Any]]:
        """Finished rows by key (the last one wins); a torn or corrupt line is skipped."""
        rows: dict[str, dict[str, Any]] = {}
        if not self.path.exists():
            return rows
        with self.path.open("rb") as fh:
            for line in fh:
                try:
                    row = json.loads(line)
                except (json.JSONDecodeError, UnicodeDecodeError):
                    continue
                if isinstance(row, dict) and isinstance(row.get("key"), str):
                    rows[row["key"]] = row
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
