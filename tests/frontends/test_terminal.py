"""How the command line ends: a reader that goes away loses no output file, SIGTERM is
Ctrl-C (exit 130, the resume command printed). Real processes, bounded in time."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from coop_qp.terminal import resume_hint

CLI = [sys.executable, "-m", "coop_qp.cli"]


def _wait_for(predicate, timeout: float, what: str) -> None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(0.1)


@pytest.mark.slow
def test_compare_piped_into_head_still_writes_its_json(tmp_path):
    """'coop-qp compare ... --json P.json | head -1': every run done, P.json written, and
    the command does not die of the closed pipe (it exited 141 before the first write)."""
    out = tmp_path / "P.json"
    command = [*CLI, "compare", "two_panda_box", "--controllers", "augmented_object",
               "--allocators", "alpha,equal,pinv", "--duration", "0.01", "--json", str(out)]  # fmt: skip
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stderr is not None
    first = proc.stdout.readline()
    proc.stdout.close()  # the reader goes away after one line, as 'head -1' does
    err = proc.stderr.read()
    assert proc.wait(240) == 0, err
    assert first.startswith("[1/3] alpha: ok")
    assert [r["strategy"] for r in json.loads(out.read_text())] == ["alpha", "equal", "pinv"]
    assert "Traceback" not in err


@pytest.mark.slow
def test_sigterm_ends_a_sweep_like_ctrl_c_with_the_resume_command(tmp_path):
    """SIGTERM in the middle of a sweep: exit 130, the finished runs kept whole, and the
    command that resumes it printed (it died with -15 and no word before)."""
    store = tmp_path / "s.jsonl"
    command = [*CLI, "sweep", "two_panda_box", "object.mass", "1,2,3,4,5", "--out", str(store),
               "--duration", "0.3", "-q"]  # fmt: skip
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(lambda: store.is_file() and store.read_text().count("\n") >= 1, 180, "a run")
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "coop-qp: interrupted; finished runs are in" in err
    assert "To resume, run the same command: coop-qp sweep two_panda_box object.mass" in err
    assert "Traceback" not in err
    lines = store.read_text().splitlines()
    assert 1 <= len(lines) < 5 and all(json.loads(line)["status"] == "ok" for line in lines)


def test_the_resume_hint_names_the_store_and_the_command(monkeypatch):
    """The hint quotes the command line as a shell would need it."""
    monkeypatch.setattr(sys, "argv", ["coop-qp", "sweep", "my task", "object.mass", "1,2"])
    assert resume_hint(Path("out/s.jsonl")) == (
        "coop-qp: interrupted; finished runs are in out/s.jsonl. To resume, run the same "
        "command: coop-qp sweep 'my task' object.mass 1,2"
    )
