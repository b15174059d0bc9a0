"""One call runs a task: ``coop_qp.run("two_panda_box")``."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from coop_qp.metrics import Metrics, compute_metrics
from coop_qp.reports import controller_report
from coop_qp.scenario.assembly import Assembly, assemble
from coop_qp.scenario.task_file import DEFAULT_TASK, Scenario, load_scenario
from coop_qp.simulation.log import RunLog
from coop_qp.simulation.mujoco_scene import Scene
from coop_qp.simulation.observer import RunObserver
from coop_qp.simulation.runner import LoopSettings, run_closed_loop
from coop_qp.status import StatusLimits


@dataclass(frozen=True)
class RunResult:
    """Metrics and full log of one run."""

    metrics: Metrics
    log: RunLog
    assembly: Assembly


def make_scene(assembly: Assembly) -> Scene:
    """The MuJoCo scene of an assembled task, with the true object."""
    sc = assembly.scenario
    return Scene(
        assembly.arms,
        sc.object,
        sc.object_pose.se3(),
        [a.grasp.se3() for a in sc.arms],
        timestep=sc.dt,
    )


def run(
    task: str | Path | Scenario = DEFAULT_TASK,
    controller: str | None = None,
    allocator: str | None = None,
    duration: float | None = None,
    observers: Sequence[RunObserver] = (),
    progress: bool = False,
    limits: StatusLimits | None = None,
) -> RunResult:
    """Simulate a task in MuJoCo with its controller in the loop.

    Args:
        task: a task name in ``tasks/``, a path to a task file, or a Scenario.
        controller: override the task's controller type (e.g. ``"qp"``).
        allocator: override the task's allocator (e.g. ``"equal"``).
        duration: override the task's duration [s].
        observers: run observers (e.g. a live viewer).
        progress: show a progress bar.
        limits: thresholds of the run status (default: the task's ``[limits]``).

    Returns:
        The metrics, the log and the assembled objects. A run that saturates, loses
        tracking, diverges or whose controller fails returns normally, with
        ``metrics.status`` (a :class:`~coop_qp.status.RunStatus` value) saying which, and
        ``metrics.status_detail`` why.
    """
    scenario = task if isinstance(task, Scenario) else load_scenario(task)
    assembly = assemble(scenario, controller, allocator)
    scene = make_scene(assembly)
    settings = LoopSettings(duration=duration or scenario.duration)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(
            total=int(round(settings.duration / scenario.dt)),
            unit="tick",
            desc=scenario.name,
            leave=False,
        )
    alloc_name = getattr(getattr(assembly.controller, "allocator", None), "name", "") or ""
    try:
        log = run_closed_loop(
            scene,
            assembly.controller,
            assembly.q0,
            settings,
            task=scenario.name,
            allocator=alloc_name,
            observers=observers,
            progress=bar,
        )
    finally:
        if bar is not None:
            bar.close()
    metrics = compute_metrics(
        log, controller_report(log, assembly.params), limits or scenario.limits
    )
    return RunResult(metrics=metrics, log=log, assembly=assembly)
