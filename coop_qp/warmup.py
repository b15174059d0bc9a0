"""``coop-qp compile``: compile every kernel the shipped tasks use, once, in parallel.

numba compiles a kernel the first time a process calls it and keeps the machine code in
``coop_qp/kernels/__pycache__`` (``cache=True``); a later process loads it in milliseconds.
A first ``coop-qp run`` therefore pays for the kernels of its own configuration, one after
the other; the test suite, which runs every controller, pays for the rest the same way.

:func:`compile_kernels` fills the cache up front: it runs every shipped configuration
(:func:`warm_up_jobs`: each shipped task with its own controller and with every registered
controller, every registered allocator on the default task) for two ticks, in separate
processes (one per CPU core by default), so that different kernels compile at the same
time. Nothing here names a kernel: what a configuration compiles is what its run calls,
and each job reports the kernels it compiled (numba's compile events, whose functions are
the ones :func:`coop_qp.kernels.jit` decorated) and how long it took.
"""

from __future__ import annotations

import multiprocessing
import os
import time
from collections import Counter
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any

from coop_qp.exceptions import CoopQPError
from coop_qp.kernels import JIT, NOT_COMPILED, kernel_name

WARM_UP_TICKS = 2
"""Ticks each configuration runs: the first compiles (or loads) what it calls."""


@dataclass(frozen=True)
class WarmUpJob:
    """One configuration to run for :data:`WARM_UP_TICKS` ticks.

    Attributes:
        task: a shipped task's name.
        controller: a controller type (None: the task's own).
        allocator: an allocator (None: the task's own, where the controller uses one).
    """

    task: str
    controller: str | None = None
    allocator: str | None = None

    def label(self) -> str:
        """``task``, ``task --controller C`` or ``task --allocator A``."""
        out = self.task
        if self.controller is not None:
            out += f" --controller {self.controller}"
        if self.allocator is not None:
            out += f" --allocator {self.allocator}"
        return out


@dataclass(frozen=True)
class WarmUpReport:
    """What one job did.

    Attributes:
        job: the configuration.
        seconds: its wall time in its worker process [s] (compilation included).
        compiled: ``module.function`` of each kernel it compiled (not found in the cache),
            with the seconds each took (its callees included).
        problem: why the configuration could not run (e.g. a controller the task's grasps
            do not admit), None when it ran.
    """

    job: WarmUpJob
    seconds: float
    compiled: tuple[tuple[str, float], ...]
    problem: str | None = None


def warm_up_jobs() -> list[WarmUpJob]:
    """Every configuration worth compiling for, the most distinct first (so that the first
    jobs of parallel workers compile different kernels): the default task, every registered
    controller on it, then every registered allocator there, then each known task
    (:func:`~coop_qp.scenario.task_file.known_tasks`: the shipped ones and the user's) with
    its own controller and with every registered controller."""
    from coop_qp.allocators.registry import allocator_registry
    from coop_qp.controllers.registry import controller_registry
    from coop_qp.scenario.task_file import DEFAULT_TASK, known_tasks, load_scenario

    controllers = list(controller_registry())
    tasks = [DEFAULT_TASK, *(t for t in known_tasks() if t != DEFAULT_TASK)]
    own: dict[str, tuple[str, str]] = {}
    for task in tasks:
        try:
            spec = load_scenario(task).controller
        except CoopQPError:
            continue  # a broken task file: `coop-qp tasks` names it
        own[task] = (spec.type, spec.allocator)
    jobs = []
    if DEFAULT_TASK in own:
        ctype, alloc = own[DEFAULT_TASK]
        jobs.append(WarmUpJob(DEFAULT_TASK))
        jobs += [WarmUpJob(DEFAULT_TASK, controller=c) for c in controllers if c != ctype]
        jobs += [WarmUpJob(DEFAULT_TASK, allocator=a) for a in allocator_registry() if a != alloc]
    for task in tasks[1:]:
        if task in own:
            jobs.append(WarmUpJob(task))
            jobs += [WarmUpJob(task, controller=c) for c in controllers if c != own[task][0]]
    return jobs


def run_job(job: WarmUpJob) -> WarmUpReport:
    """Run ``job`` for :data:`WARM_UP_TICKS` ticks in this process; report what compiled."""
    from coop_qp.api import run
    from coop_qp.scenario.task_file import load_scenario

    start = time.perf_counter()
    with _compile_events() as compiled:
        try:
            scenario = load_scenario(job.task)
            run(
                scenario,
                controller=job.controller,
                allocator=job.allocator,
                duration=WARM_UP_TICKS * scenario.dt,
            )
            problem = None
        except CoopQPError as exc:
            problem = str(exc)
    return WarmUpReport(job, time.perf_counter() - start, tuple(compiled), problem)


def compile_kernels(
    jobs: list[WarmUpJob] | None = None,
    workers: int | None = None,
    on_job: Callable[[int, int, WarmUpReport], None] | None = None,
) -> list[WarmUpReport]:
    """Run ``jobs`` (default :func:`warm_up_jobs`) in ``workers`` processes (default: the
    CPU cores this process may use); ``on_job(k, n, report)`` after each, in the order
    they finish. Returns the reports in the order of ``jobs``.

    Raises:
        OptionalDependencyError: the kernels are not compiled (numba missing, or
            ``COOP_QP_NO_JIT=1``): there is nothing to compile.
    """
    from coop_qp.exceptions import OptionalDependencyError

    if not JIT:
        raise OptionalDependencyError(f"nothing to compile: {NOT_COMPILED}.")
    jobs = warm_up_jobs() if jobs is None else jobs
    n = workers or len(os.sched_getaffinity(0))
    reports: dict[int, WarmUpReport] = {}
    context = multiprocessing.get_context("spawn")  # no numba or MuJoCo state forked
    with ProcessPoolExecutor(max_workers=max(1, min(n, len(jobs))), mp_context=context) as ex:
        futures = {ex.submit(run_job, job): k for k, job in enumerate(jobs)}
        for done, future in enumerate(as_completed(futures), start=1):
            report = future.result()
            reports[futures[future]] = report
            if on_job is not None:
                on_job(done, len(jobs), report)
    return [reports[k] for k in range(len(jobs))]


class _compile_events:  # noqa: N801 - used as a context manager, like a function
    """Collect ``(kernel, seconds)`` of every top-level numba compilation in the block."""

    def __init__(self) -> None:
        self.records: list[tuple[str, float]] = []
        self._starts: list[float] = []
        self._listener: Any = None

    def __enter__(self) -> list[tuple[str, float]]:
        from numba.core import event

        outer = self

        class Listener(event.Listener):  # type: ignore[misc]
            def on_start(self, ev: Any) -> None:
                outer._starts.append(time.perf_counter())

            def on_end(self, ev: Any) -> None:
                start = outer._starts.pop()
                if not outer._starts:  # a callee's compilation is part of its caller's
                    name = kernel_name(ev.data["dispatcher"])
                    outer.records.append((name, time.perf_counter() - start))

        self._listener = Listener()
        event.register("numba:compile", self._listener)
        return self.records

    def __exit__(self, *exc: object) -> None:
        from numba.core import event

        event.unregister("numba:compile", self._listener)


def summary(reports: list[WarmUpReport], wall: float) -> Iterator[str]:
    """The lines ``coop-qp compile`` prints after its jobs: per kernel compiled, the
    seconds; a kernel compiled more than once by one configuration (one signature per
    call site: a first use that pays twice); the totals."""
    per_kernel: dict[str, float] = {}
    for r in reports:
        for name, seconds in r.compiled:
            per_kernel[name] = per_kernel.get(name, 0.0) + seconds
    for name, seconds in sorted(per_kernel.items(), key=lambda kv: -kv[1]):
        yield f"  {name:<48} {seconds:7.1f} s"
    for r in reports:
        counts = Counter(name for name, _ in r.compiled)
        for name, n in counts.items():
            if n > 1:
                yield (
                    f"  note: {name} compiled {n} times in one run ({r.job.label()}): its "
                    f"calls pass different argument types (e.g. C- and Fortran-ordered "
                    f"arrays), and every new type compiles it anew"
                )
    refused = sum(r.problem is not None for r in reports)
    yield (
        f"{len(per_kernel)} kernels compiled ({sum(per_kernel.values()):.1f} s of compilation) "
        f"by {len(reports)} configurations ({refused} not admitted by their task) in "
        f"{wall:.1f} s; later runs load them from the cache."
    )
