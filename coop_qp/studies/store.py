"""A JSON-lines store of finished runs, shared by ``coop-qp sweep`` and ``coop-qp stress``.

One line per run, appended and flushed as soon as the run finishes, so a killed sweep loses
only the runs in flight and the same command resumes. Each record carries a ``store_key``:
a hash of the task content (the parsed TOML, so comments do not count), the varied field
and value, the controller, the allocator and the run settings (duration, status limits).
A store reused with another task or field therefore redoes the runs instead of reporting
old numbers under the new name.

Every read and append holds an exclusive :func:`fcntl.flock` on ``<store>.lock``; an append
first re-reads the keys written since, so two processes writing the same store never record
a run twice. A last line cut by a crash (no newline) is cut off before the next append,
never glued to the next record; that run is simply redone.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from coop_qp.metrics import json_default

KEY = "store_key"


def content_hash(data: Any) -> str:
    """SHA-256 (hex) of a JSON-able value, independent of key order."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), default=json_default)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def run_key(
    task_hash: str,
    field: str,
    value: float,
    controller: str | None,
    allocator: str | None,
    settings: dict[str, Any],
) -> str:
    """The key of one run in a store (hex, 24 characters)."""
    return content_hash([task_hash, field, value, controller, allocator, settings])[:24]


class RunStore:
    """Records of finished runs in a JSON-lines file; see the module docstring."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.lock_path = self.path.with_name(self.path.name + ".lock")

    @contextlib.contextmanager
    def _locked(self) -> Iterator[None]:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.lock_path, "a") as lock:
            fcntl.flock(lock.fileno(), fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(lock.fileno(), fcntl.LOCK_UN)

    def _read_unlocked(self) -> dict[str, dict[str, Any]]:
        records: dict[str, dict[str, Any]] = {}
        if not self.path.is_file():
            return records
        with open(self.path, encoding="utf-8") as f:
            for line in f:
                if not line.endswith("\n"):
                    break  # a line cut by a crash: its run is redone
                try:
                    row = json.loads(line)
                except json.JSONDecodeError:
                    continue
                if isinstance(row, dict) and KEY in row:
                    records.setdefault(row[KEY], row)
        return records

    def _repair_unlocked(self) -> None:
        """Cut a last line that has no newline (written by a process that was killed)."""
        if not self.path.is_file():
            return
        with open(self.path, "rb+") as f:
            size = f.seek(0, os.SEEK_END)
            if size == 0:
                return
            f.seek(size - 1)
            if f.read(1) == b"\n":
                return
            # Walk back to the last newline; everything after it is the torn record.
            pos = size
            block = 4096
            while pos > 0:
                start = max(0, pos - block)
                f.seek(start)
                chunk = f.read(pos - start)
                idx = chunk.rfind(b"\n")
                if idx >= 0:
                    f.truncate(start + idx + 1)
                    return
                pos = start
            f.truncate(0)

    def records(self) -> dict[str, dict[str, Any]]:
        """Every complete record by key (the first one of a key, if a file holds two)."""
        with self._locked():
            return self._read_unlocked()

    def append(self, record: dict[str, Any]) -> bool:
        """Append one record (it must hold ``store_key``); False if the key was already there."""
        line = json.dumps(record, default=json_default)
        with self._locked():
            self._repair_unlocked()
            if record[KEY] in self._read_unlocked():
                return False
            with open(self.path, "a", encoding="utf-8") as f:
                f.write(line + "\n")
                f.flush()
                os.fsync(f.fileno())
        return True
