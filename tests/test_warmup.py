"""``coop-qp compile``: every configuration run briefly, in parallel processes, reporting the
kernels it compiled."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from coop_qp.allocators import registry as allocators
from coop_qp.controllers.registry import controller_registry
from coop_qp.exceptions import OptionalDependencyError
from coop_qp.kernels import JIT, KERNELS, kernel_name
from coop_qp.scenario.task_file import DEFAULT_TASK, known_tasks
from coop_qp.warmup import WarmUpJob, WarmUpReport, compile_kernels, run_job, summary, warm_up_jobs


def test_the_jobs_come_from_the_registries_and_the_tasks_not_from_kernel_names(monkeypatch):
    """Every registered controller and allocator runs on the default task, every known task
    with its own controller; an allocator registered later (a plugin) is in the jobs too;
    the first jobs are different controllers (parallel workers compile different kernels)."""
    jobs = warm_up_jobs()
    on_default = {j.controller for j in jobs if j.task == DEFAULT_TASK}
    assert set(controller_registry()) - {"augmented_object"} <= on_default
    assert {j.task for j in jobs if j.controller is None and j.allocator is None} == set(
        known_tasks()
    )
    assert jobs[0] == WarmUpJob(DEFAULT_TASK) and jobs[1].controller is not None
    assert len(set(jobs)) == len(jobs)
    shipped = dict(allocators.allocator_registry())
    monkeypatch.setattr(allocators, "allocator_registry", lambda: {**shipped, "mine": None})
    assert WarmUpJob(DEFAULT_TASK, allocator="mine") in warm_up_jobs()


def test_a_job_reports_what_it_compiled_and_a_refused_one_says_why():
    """A job runs its configuration (the kernels it compiled are functions jit decorated);
    a configuration its task does not admit reports the task's reason instead of failing."""
    report = run_job(WarmUpJob(DEFAULT_TASK, controller="qp"))
    assert report.problem is None and report.seconds > 0
    names = {kernel_name(k) for k in KERNELS}
    assert {name for name, _ in report.compiled} <= names
    refused = run_job(WarmUpJob("two_panda_pads", controller="adaptive"))
    assert "the adaptive controller assumes rigid (weld) grasps" in (refused.problem or "")


def test_jobs_run_in_worker_processes_and_come_back_in_order():
    """Two jobs in two processes: both reports, in the order of the jobs, each with the
    time it took in its worker (without numba: refused, nothing to compile)."""
    jobs = [WarmUpJob(DEFAULT_TASK), WarmUpJob(DEFAULT_TASK, allocator="equal")]
    if not JIT:
        with pytest.raises(OptionalDependencyError, match="nothing to compile"):
            compile_kernels(jobs)
        return
    seen: list[int] = []
    reports = compile_kernels(jobs, workers=2, on_job=lambda k, n, r: seen.append(k))
    assert [r.job for r in reports] == jobs and sorted(seen) == [1, 2]
    assert all(r.problem is None and r.seconds > 0 for r in reports)


def test_compile_without_numba_is_a_clear_error():
    """'coop-qp compile' with COOP_QP_NO_JIT=1 exits 2 and says there is nothing to compile."""
    res = subprocess.run(
        [sys.executable, "-m", "coop_qp.cli", "compile"],
        capture_output=True,
        text=True,
        env={**os.environ, "COOP_QP_NO_JIT": "1"},
        check=False,
    )
    assert res.returncode == 2
    assert "nothing to compile: COOP_QP_NO_JIT=1 is set." in res.stderr


def test_the_summary_totals_the_kernels_and_names_one_compiled_twice_in_a_run():
    """The summary adds each kernel's seconds over the jobs, counts the jobs a task did not
    admit, and notes a kernel that one configuration compiled for two signatures."""
    job, other = WarmUpJob(DEFAULT_TASK), WarmUpJob(DEFAULT_TASK, controller="qp")
    reports = [
        WarmUpReport(job, 3.0, (("m.a", 2.0), ("m.b", 0.5))),
        WarmUpReport(other, 4.0, (("m.c", 1.0), ("m.c", 1.5))),
        WarmUpReport(WarmUpJob("x", controller="adaptive"), 0.0, (), problem="no"),
    ]
    lines = list(summary(reports, 5.0))
    assert lines[0].split() == ["m.c", "2.5", "s"] and lines[1].split() == ["m.a", "2.0", "s"]
    assert lines[3].startswith(f"  note: m.c compiled 2 times in one run ({other.label()})")
    assert lines[-1] == (
        "3 kernels compiled (5.0 s of compilation) by 3 configurations (1 not admitted by "
        "their task) in 5.0 s; later runs load them from the cache."
    )
