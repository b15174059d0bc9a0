"""Output paths checked before a run; atomic replacement of output files."""

from __future__ import annotations

import os
import stat

import pytest

from coop_qp.exceptions import OutputPathError
from coop_qp.outputs import atomic_path, atomic_write_text, check_distinct, check_output_path


def test_failed_write_keeps_the_old_file_and_leaves_no_debris(tmp_path):
    """A write that raises half-way leaves the previous content and no temporary file."""
    target = tmp_path / "metrics.json"
    atomic_write_text(target, "old")
    with pytest.raises(KeyboardInterrupt), atomic_path(target) as tmp:
        tmp.write_text("half of the new")
        raise KeyboardInterrupt
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metrics.json"]


def test_outputs_are_readable_by_others_like_any_file(tmp_path):
    """Atomic outputs get the umask's permissions, not mkstemp's private 0600."""
    old = os.umask(0o022)
    try:
        path = atomic_write_text(tmp_path / "a" / "b.txt", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644


def test_bad_output_paths_are_named_before_anything_runs(tmp_path):
    """A folder for a file, a file for a folder, a path under a file, an unwritable folder."""
    (tmp_path / "f.txt").write_text("")
    cases = [
        (tmp_path, {}, f"--json {tmp_path}: is a folder; give a file name inside it."),
        (
            tmp_path / "f.txt",
            {"folder": True},
            f"--json {tmp_path / 'f.txt'}: is a file; give a folder.",
        ),
        (
            tmp_path / "f.txt" / "m.json",
            {},
            f"--json {tmp_path / 'f.txt' / 'm.json'}: lies under {tmp_path / 'f.txt'}, which is a file.",
        ),
    ]
    for path, kw, message in cases:
        with pytest.raises(OutputPathError) as info:
            check_output_path(path, "--json", **kw)
        assert str(info.value) == message
    with pytest.raises(
        OutputPathError, match=r"^--json /proc/m.json: the folder /proc is not writable"
    ):
        check_output_path("/proc/m.json", "--json")
    assert check_output_path(tmp_path / "new" / "m.json", "--json").parent.is_dir()


def test_a_link_keeps_being_a_link_and_its_target_is_replaced(tmp_path):
    """Writing through a symbolic link replaces the file it points to; the link stays."""
    real = tmp_path / "real.json"
    real.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(real.name)
    assert check_output_path(link, "--json") == link
    atomic_write_text(link, "new")
    assert link.is_symlink()
    assert real.read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.json", "real.json"]


def test_devices_and_fifos_are_written_into_not_replaced(tmp_path, capsys):
    """/dev/null stays a device; a FIFO receives the bytes (its reader waited for, with a
    word) and stays a FIFO; no temporary file is left beside either."""
    import threading

    atomic_write_text("/dev/null", "discarded")
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)
    assert str(check_output_path("/dev/null", "--json")) == "/dev/null"
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got: list[str] = []
    reader = threading.Timer(0.5, lambda: got.append(fifo.read_text()))
    reader.start()  # after the write began: the writer waits for it, and says so
    atomic_write_text(fifo, "through the pipe")
    reader.join(10)
    assert got == ["through the pipe"]
    assert f"coop-qp: waiting for a reader of the FIFO {fifo}" in capsys.readouterr().err
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pipe"]


def test_an_output_that_is_an_input_or_another_output_is_refused(tmp_path):
    """The same file under two names (relative, through a link, a hard link) is refused,
    naming both options; devices may take several outputs."""
    task = tmp_path / "task.toml"
    task.write_text("x")
    (tmp_path / "alias.toml").symlink_to(task.name)
    os.link(task, tmp_path / "hard.toml")
    for other in ("alias.toml", "hard.toml", "task.toml"):
        with pytest.raises(OutputPathError) as info:
            check_distinct({"--out": tmp_path / other}, {"TASK": task})
        assert str(info.value) == (
            f"--out {tmp_path / other}: is the same file as TASK (an input of this command); "
            f"writing it would destroy it. Give --out another path."
        )
    with pytest.raises(OutputPathError, match="is the same file as --json .another output"):
        check_distinct({"--json": tmp_path / "x.npz", "--save": tmp_path / "." / "x.npz"})
    check_distinct({"--json": "/dev/null", "--save": "/dev/null"})
    check_distinct({"--json": tmp_path / "a.json", "--save": tmp_path / "a.npz"}, {"TASK": task})
    assert task.read_text() == "x"


def test_an_empty_output_path_is_refused():
    """``--json ''`` is an error, not a silent no-op."""
    with pytest.raises(OutputPathError, match=r"^--html : is empty; give a file name\.$"):
        check_output_path("", "--html")
