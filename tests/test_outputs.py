"""Output paths checked before a run; atomic replacement of output files."""

from __future__ import annotations

import os
import stat

import pytest

from coop_qp.exceptions import OutputPathError
from coop_qp.outputs import atomic_path, atomic_write_text, check_output_path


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
