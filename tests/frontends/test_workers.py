"""Worker processes end with their parent: after SIGTERM, and after ``kill -9`` of the
command, no worker and no resource tracker is left. Real processes, bounded in time."""

from __future__ import annotations

import importlib.util
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from coop_qp.exceptions import OptionError
from coop_qp.studies.workers import check_workers, max_workers

CLI = [sys.executable, "-m", "coop_qp.cli"]


def _children(pid: int) -> set[int]:
    """Every living descendant of ``pid`` (read from /proc)."""
    parent: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if fields[0] != "Z":
            parent[int(entry.name)] = int(fields[1])
    out: set[int] = set()
    frontier = {pid}
    while frontier:
        frontier = {p for p, pp in parent.items() if pp in frontier} - out
        out |= frontier
    return out


def _alive(pids: set[int]) -> set[int]:
    alive = set()
    for p in pids:
        try:
            state = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            alive.add(p)
    return alive


def _start_sweep(tmp_path: Path) -> tuple[subprocess.Popen[str], set[int]]:
    """A two-worker sweep over the task's duration, once both workers are in long runs
    (after the two short first runs are in the store); its descendants. (An idle worker
    ended when its queue closed; one in a run outlived the command by that run.)"""
    store = tmp_path / "s.jsonl"
    command = [*CLI, "sweep", "two_panda_box", "duration", "0.02,0.03,60,61,62,63", "--out",
               str(store), "--workers", "2", "-q"]  # fmt: skip
    proc = subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )
    deadline = time.monotonic() + 240
    while not (store.is_file() and store.read_text().count("\n") >= 2):
        if time.monotonic() > deadline or proc.poll() is not None:
            proc.kill()
            raise AssertionError(f"the short runs did not finish: {proc.communicate()[1]}")
        time.sleep(0.2)
    time.sleep(2.0)  # both workers now in a 60 s run
    kids = _children(proc.pid)
    assert len(kids) >= 3, kids  # two workers and the resource tracker
    return proc, kids


def _gone_within(pids: set[int], seconds: float) -> set[int]:
    deadline = time.monotonic() + seconds
    while _alive(pids) and time.monotonic() < deadline:
        time.sleep(0.2)
    left = _alive(pids)
    for p in left:  # never leave them to the next test
        subprocess.run(["kill", "-9", str(p)], check=False)
    return left


@pytest.mark.slow
def test_sigterm_ends_the_workers_with_exit_130(tmp_path):
    """SIGTERM to a two-worker sweep: exit 130 with the resume hint, no process left."""
    proc, kids = _start_sweep(tmp_path)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "To resume, run the same command" in err and "Traceback" not in err
    assert _gone_within(kids, 10) == set()


@pytest.mark.slow
def test_kill_9_of_the_command_ends_its_workers(tmp_path):
    """kill -9 of the command (no handler runs): its workers and resource tracker end too."""
    proc, kids = _start_sweep(tmp_path)
    proc.kill()
    proc.wait(30)
    assert _gone_within(kids, 10) == set()  # (they outlived it by the run in flight)
    proc.communicate(timeout=30)


def test_worker_counts_are_bounded_by_the_cores():
    """--workers 1000 is refused with the bound and the cluster as the way to more."""
    assert check_workers(max_workers()) == max_workers()
    with pytest.raises(OptionError) as info:
        check_workers(1000)
    assert str(info.value).startswith(f"--workers: must be from 1 to {max_workers()}, got 1000.")
    assert "use a cluster (--cluster)" in str(info.value)


def _die(spec: object) -> dict[str, object]:
    """A run whose worker process dies (module level: picklable)."""
    os._exit(7)


def test_a_worker_that_dies_is_a_package_error_naming_the_resume(tmp_path):
    """A killed worker (BrokenProcessPool) ends the study with WorkerLostError, not exit 3."""
    from coop_qp.exceptions import WorkerLostError
    from coop_qp.studies.sweep import run_sweep

    with pytest.raises(WorkerLostError, match="a worker process died in the middle of a run"):
        run_sweep(
            "two_panda_box", "object.mass", [1.0, 2.0], tmp_path / "s.jsonl", workers=2,
            progress=False, run_fn=_die,
        )  # fmt: skip


@pytest.mark.skipif(
    importlib.util.find_spec("distributed") is None, reason="needs the cluster extra"
)
def test_a_scheduler_without_workers_is_announced_then_refused(monkeypatch, capsys):
    """A Dask scheduler with no worker: a line says what the study waits for, then an
    OptionError with the fix (it waited silently forever)."""
    from distributed import LocalCluster

    from coop_qp.studies import workers

    monkeypatch.setattr(workers, "CLUSTER_WORKER_WAIT", 1.0)
    with (
        LocalCluster(n_workers=0, processes=False, dashboard_address=None) as cluster,
        pytest.raises(OptionError, match="has had no worker for 1 s"),
        workers.open_executor(cluster=cluster.scheduler_address),
    ):
        pass
    assert "has no workers yet; waiting up to 1 s" in capsys.readouterr().err
