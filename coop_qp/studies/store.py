"""A JSON-lines store of finished runs, shared by ``coop-qp sweep`` and ``coop-qp stress``.

One line per run, appended and flushed as soon as the run finishes, so a killed sweep loses
only the runs in flight and the same command resumes. Each record carries a ``store_key``:
a hash of the task content (the parsed TOML, so comments do not count), the varied field
and value, the controller, the allocator and the run settings (duration, status limits).
A store reused with another task or field therefore redoes the runs instead of reporting
old numbers under the new name.

Every read and append holds an exclusive lock on ``<store>.lock`` (the portable
:mod:`filelock`; a wait for another process that holds it is announced on stderr); an append
first re-reads the keys written since, so two processes writing the same store never record
a run twice. A last line cut by a crash (no newline) is cut off before the next append,
never glued to the next record; that run is simply redone. Lines are strict JSON (``null``
where a metric has no value).

What is not a store is refused, never repaired: a file whose first line is not a run record
(a task file, notes, a binary), a FIFO, a device or a folder. A record that is damaged (not
JSON, not a table, a key or status of the wrong type) is skipped, and its run redone.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import stat
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import filelock

from coop_qp.exceptions import StoreError
from coop_qp.metrics import json_default, json_safe

KEY = "store_key"
LOCK_NOTICE_S = 2.0  # [s] of waiting for the lock before saying so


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


_TEXT_FIELDS = ("status", "status_detail", "strategy", "sweep_field", "controller", "allocator")
_NUMBER_FIELDS = (
    "sweep_value",
    "ticks",
    "saturated_ticks",
    "position_error_max_m",
    "peak_torque_ratio",
)


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def is_record(row: Any) -> bool:
    """True for a run record as the store writes it: a table with a string ``store_key``,
    whose fields that sweeps and stress searches read have their types (text, or a number
    or null)."""
    if not (isinstance(row, dict) and isinstance(row.get(KEY), str)):
        return False
    if any(k in row and not isinstance(row[k], str | None) for k in _TEXT_FIELDS):
        return False
    return not any(k in row and not (row[k] is None or _is_number(row[k])) for k in _NUMBER_FIELDS)


def _parse(line: bytes) -> Any:
    try:
        return json.loads(line.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        return None


class RunStore:
    """Records of finished runs in a JSON-lines file; see the module docstring.

    Attributes:
        path: the store.
        lock_path: the lock file beside it.
        skipped: damaged lines skipped by the last read (their runs are redone).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.lock_path = self.path.with_name(self.path.name + ".lock")
        self.skipped = 0
        # The keys of the complete lines read so far, where they end [bytes] and which file
        # they were in (device, inode): an append reads only what was written since, so a
        # campaign's N appends cost O(N), not O(N^2).
        self._keys: set[str] = set()
        self._offset = 0
        self._file: tuple[int, int] | None = None

    def _error(self, problem: str, exc: OSError | None = None) -> StoreError:
        reason = f" ({exc.strerror or exc})" if exc is not None else ""
        return StoreError(self.path, f"{problem}{reason}")

    @contextlib.contextmanager
    def _locked(self) -> Iterator[None]:
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            lock = filelock.FileLock(str(self.lock_path))
            try:
                lock.acquire(timeout=LOCK_NOTICE_S)
            except filelock.Timeout:
                print(
                    f"coop-qp: waiting for the lock {self.lock_path}: another process is "
                    f"reading or writing the store {self.path} (Ctrl-C to stop).",
                    file=sys.stderr,
                    flush=True,
                )
                lock.acquire()
        except OSError as exc:
            raise self._error(f"its lock file {self.lock_path} cannot be opened", exc) from exc
        try:
            yield
        finally:
            lock.release()

    def _check_kind(self) -> bool:
        """False if there is no store yet; raise if the path is not a regular file."""
        try:
            mode = os.stat(self.path).st_mode
        except FileNotFoundError:
            return False
        except OSError as exc:
            raise self._error("cannot be read", exc) from exc
        if not stat.S_ISREG(mode):
            raise self._error(
                "is not a regular file (a folder, a FIFO or a device); a store is a file that "
                "sweep and stress append to. Give --out a file name"
            )
        return True

    def _read_unlocked(self) -> dict[str, dict[str, Any]]:
        records: dict[str, dict[str, Any]] = {}
        self.skipped = 0
        self._keys, self._offset, self._file = set(), 0, None
        if not self._check_kind():
            return records
        try:
            with open(self.path, "rb") as f:
                st = os.fstat(f.fileno())
                data = f.read()
        except OSError as exc:
            raise self._error("cannot be read", exc) from exc
        lines = data.split(b"\n")
        complete, torn = lines[:-1], lines[-1]
        first = complete[0] if complete else torn
        if first.strip() and not (is_record(_parse(first)) or (not complete and first[:1] == b"{")):
            raise self._error(
                "is not a run store of coop_qp (its first line is not a run record), and a "
                "store is appended to. Give --out a new file, or a store written by "
                "'coop-qp sweep' or 'coop-qp stress'"
            )
        for line in complete:
            row = _parse(line)
            if not is_record(row):
                self.skipped += bool(line.strip())
                continue
            records.setdefault(row[KEY], row)
        self._keys = set(records)
        self._offset = len(data) - len(torn)
        self._file = (st.st_dev, st.st_ino)
        return records

    def _keys_unlocked(self) -> set[str]:
        """The keys in the store: those read before, plus the complete lines written since
        (by this or another process); the whole file again if it was replaced or cut."""
        if self._file is None:
            self._read_unlocked()
            return self._keys
        try:
            with open(self.path, "rb") as f:
                st = os.fstat(f.fileno())
                replaced = (st.st_dev, st.st_ino) != self._file or st.st_size < self._offset
                if not replaced:
                    f.seek(self._offset)
                    data = f.read()
        except FileNotFoundError:
            self._keys, self._offset, self._file = set(), 0, None
            return self._keys
        except OSError as exc:
            raise self._error("cannot be read", exc) from exc
        if replaced:
            self._read_unlocked()
            return self._keys
        end = data.rfind(b"\n") + 1
        for line in data[:end].split(b"\n")[:-1]:
            row = _parse(line)
            if is_record(row):
                self._keys.add(row[KEY])
        self._offset += end
        return self._keys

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
        """Every complete record by key (the first one of a key, if a file holds two).

        Raises:
            StoreError: the path is not a store (another kind of file, a FIFO, a folder) or
                cannot be read, or its lock cannot be taken.
        """
        with self._locked():
            return self._read_unlocked()

    def append(self, record: dict[str, Any]) -> bool:
        """Append one record (it must hold ``store_key``); False if the key was already there.

        Raises:
            StoreError: as :meth:`records`, or the line cannot be written (a full disk: the
                store is left as it was).
        """
        line = json.dumps(json_safe(record), allow_nan=False, default=json_default)
        with self._locked():
            if record[KEY] in self._keys_unlocked():
                return False
            try:
                self._repair_unlocked()
                with open(self.path, "ab") as f:
                    size = f.tell()
                    try:
                        f.write((line + "\n").encode("utf-8"))
                        f.flush()
                        os.fsync(f.fileno())
                    except OSError:
                        with contextlib.suppress(OSError):
                            f.truncate(size)
                        raise
                    st = os.fstat(f.fileno())
            except OSError as exc:
                raise self._error("cannot be written", exc) from exc
            self._keys.add(record[KEY])
            # The repair cut the file to its last complete line, which the read had reached.
            ids = (st.st_dev, st.st_ino)
            if size == self._offset and self._file in (ids, None):  # None: a new store
                self._offset, self._file = st.st_size, ids
            else:
                self._file = None  # read it all again next time
        return True
