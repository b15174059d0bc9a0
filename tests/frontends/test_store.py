"""The run store of sweep and stress: what is not a store is refused and left as it is;
damaged records are skipped and redone; lines are strict JSON; a held lock is announced."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from coop_qp.exceptions import StoreError
from coop_qp.studies import store as store_module
from coop_qp.studies.store import RunStore

RECORD = {"store_key": "k" * 24, "status": "ok", "sweep_value": 1.0}


def test_a_file_that_is_not_a_store_is_refused_and_left_unchanged(tmp_path):
    """Notes, a task file, a binary: refused with the store's message; not one byte cut."""
    for name, content in (
        ("notes.txt", b"my notes\nthe last line without newline"),
        ("task.toml", b'name = "x"\n[object]\nmass = 2.0\n'),
        ("blob.bin", bytes(range(256)) * 4),
    ):
        path = tmp_path / name
        path.write_bytes(content)
        with pytest.raises(StoreError) as info:
            RunStore(path).append(dict(RECORD))
        assert str(info.value).startswith(
            f"store {path}: is not a run store of coop_qp (its first line is not a run record)"
        )
        assert path.read_bytes() == content


def test_a_fifo_or_a_folder_is_not_a_store(tmp_path):
    """A FIFO (which would block the read forever) and a folder are refused at once."""
    fifo = tmp_path / "fifo.jsonl"
    os.mkfifo(fifo)
    (tmp_path / "dir.jsonl").mkdir()
    for path in (fifo, tmp_path / "dir.jsonl"):
        with pytest.raises(StoreError, match="is not a regular file"):
            RunStore(path).records()


def test_a_lock_path_that_is_a_folder_is_a_store_error(tmp_path):
    """The lock file a folder: a StoreError naming it, not a traceback."""
    (tmp_path / "s.jsonl.lock").mkdir()
    with pytest.raises(StoreError, match=r"its lock file .*s\.jsonl\.lock cannot be opened"):
        RunStore(tmp_path / "s.jsonl").records()


def test_damaged_records_are_skipped_and_their_runs_redone(tmp_path):
    """Lines that are not JSON, not tables, or have fields of the wrong type are skipped
    (counted); the good records are served; a redone run is appended after them."""
    path = tmp_path / "s.jsonl"
    good = json.dumps(RECORD)
    bad = [
        "not json",
        "[1, 2]",
        json.dumps({"store_key": 5, "status": "ok"}),
        json.dumps({"store_key": "b" * 24, "status": ["ok"]}),
        json.dumps({"store_key": "c" * 24, "status": "ok", "sweep_value": "1"}),
        '{"store_key": "' + "d" * 24 + '", "status": "ok", "ticks": {"deep": 1}}',
    ]
    path.write_text("\n".join([good, *bad]) + "\n")
    store = RunStore(path)
    assert list(store.records()) == ["k" * 24]
    assert store.skipped == len(bad)
    assert store.append({"store_key": "b" * 24, "status": "ok"})
    assert "b" * 24 in store.records()


def test_store_lines_are_strict_json(tmp_path):
    """NaN and infinity are written as null (json.loads with no NaN support reads them)."""
    path = tmp_path / "s.jsonl"
    RunStore(path).append({**RECORD, "peak_torque_ratio": math.nan, "x": [math.inf]})
    line = path.read_text()
    assert "NaN" not in line and "Infinity" not in line

    def no_constants(name: str) -> None:
        raise AssertionError(f"bare {name} in the store")

    row = json.loads(line, parse_constant=no_constants)
    assert row["peak_torque_ratio"] is None and row["x"] == [None]


def test_a_lock_held_by_another_process_is_announced(tmp_path, monkeypatch, capsys):
    """While another process holds the lock, the store says what it waits for, then goes on
    when it is released."""
    monkeypatch.setattr(store_module, "LOCK_NOTICE_S", 0.1)
    path = tmp_path / "s.jsonl"
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import filelock, sys, time\n"
            f"lock = filelock.FileLock({str(path) + '.lock'!r})\n"
            "lock.acquire(); print('held', flush=True); time.sleep(1.0); lock.release()",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        start = time.monotonic()
        assert RunStore(path).append(dict(RECORD))
        assert time.monotonic() - start >= 0.3
    finally:
        holder.wait(30)
    err = capsys.readouterr().err
    assert f"waiting for the lock {path}.lock: another process is reading or writing" in err


@settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(
    lines=st.lists(
        st.one_of(
            st.binary(max_size=40),
            st.text(max_size=40).map(str.encode),
            st.builds(
                lambda k, v: json.dumps({"store_key": k, "status": v}).encode(),
                st.one_of(st.text(max_size=5), st.integers(), st.none()),
                st.one_of(st.text(max_size=5), st.floats(), st.none(), st.lists(st.integers())),
            ),
        ),
        max_size=6,
    ),
    torn=st.booleans(),
)
def test_any_store_content_is_read_or_refused_never_a_crash(tmp_path, lines, torn):
    """Whatever bytes a store holds, reading and appending either work (every served row
    a record; the good lines kept) or raise StoreError; nothing else."""
    path = tmp_path / "fuzz.jsonl"
    data = b"\n".join(lines) + (b"" if torn else b"\n")
    path.write_bytes(data)
    store = RunStore(path)
    try:
        rows = store.records()
    except StoreError:
        assert path.read_bytes() == data  # refused: untouched
        return
    assert all(store_module.is_record(r) for r in rows.values())
    key = "z" * 24
    try:
        store.append({"store_key": key, "status": "ok"})
    except StoreError:
        return
    assert key in store.records()
    assert set(rows) <= set(store.records())


def test_a_full_disk_is_a_store_error_and_leaves_the_store_as_it_was(tmp_path, monkeypatch):
    """ENOSPC while appending: StoreError naming the store, no half line left behind."""
    import errno

    path = tmp_path / "s.jsonl"
    RunStore(path).append(dict(RECORD))
    before = path.read_bytes()

    def full(fd: int) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(store_module.os, "fsync", full)
    with pytest.raises(StoreError, match=r"cannot be written \(No space left on device\)"):
        RunStore(path).append({"store_key": "m" * 24, "status": "ok"})
    assert path.read_bytes() == before


def _rec(key: str) -> dict[str, object]:
    return {"store_key": key, "status": "ok", "peak_torque_ratio": 0.5}


def test_an_append_reads_only_what_was_written_since(tmp_path, monkeypatch):
    """After the first append, appends read only the bytes written since (the whole store
    is parsed once, not once per run), yet still see another writer's records, a torn last
    line, and a store that was replaced."""
    path = tmp_path / "runs.jsonl"
    a, b = RunStore(path), RunStore(path)
    assert a.append(_rec("k0"))
    full_reads = []
    original = RunStore._read_unlocked
    monkeypatch.setattr(
        RunStore, "_read_unlocked", lambda self: full_reads.append(self) or original(self)
    )
    for k in range(1, 50):
        assert a.append(_rec(f"k{k}"))
    assert not [s for s in full_reads if s is a]
    assert b.append(_rec("other"))  # another writer (its first append reads the file)
    assert not a.append(_rec("other"))  # seen by the incremental read
    with open(path, "ab") as f:
        f.write(b'{"store_key": "torn", "sta')  # a writer killed mid-line
    assert a.append(_rec("k50")) and not a.append(_rec("k50"))
    assert set(RunStore(path).records()) == {f"k{k}" for k in range(51)} | {"other"}
    path.unlink()
    path.write_text(json.dumps(_rec("new")) + "\n")  # replaced by another store
    assert a.append(_rec("k0"))
    assert not a.append(_rec("new"))
    assert set(RunStore(path).records()) == {"new", "k0"}
