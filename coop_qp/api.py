"""One call runs a task: ``coop_qp.run("two_panda_box")``."""

from __future__ import annotations

import dataclasses
import datetime
import enum
import pickle
import sys
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from coop_qp.allocators.registry import allocator_entry
from coop_qp.arguments import instance_arg, name_arg, observers_arg, path_arg
from coop_qp.controllers.registry import check_allocator_use, controller_entry
from coop_qp.exceptions import AllocatorNotUsedError, OptionError, UnknownNameError
from coop_qp.metrics import Metrics, compute_metrics, json_safe
from coop_qp.reports import controller_report
from coop_qp.scenario.assembly import Assembly, assemble
from coop_qp.scenario.task_file import DEFAULT_TASK, Scenario, load_scenario, tick_count
from coop_qp.simulation.log import RunLog
from coop_qp.simulation.mujoco_scene import Scene
from coop_qp.simulation.observer import RunObserver
from coop_qp.simulation.perturbations import PerturbedLoop, RandomStreams, perturb_belief
from coop_qp.simulation.runner import LoopSettings, run_closed_loop
from coop_qp.status import StatusLimits


@dataclass(frozen=True)
class RunTiming:
    """Where one run's wall time went, in this process.

    Attributes:
        total_s: from the call of :func:`run` to its return [s].
        loop_s: in the closed loop (:func:`~coop_qp.simulation.runner.run_closed_loop`:
            MuJoCo's steps, the controller, the read-out and the recorder) [s]; the rest is
            the run's fixed cost (reading the task, assembling, the scene, the metrics).
    """

    total_s: float
    loop_s: float


@dataclass(frozen=True)
class RunResult:
    """Metrics and full log of one run, and where its time went."""

    metrics: Metrics
    log: RunLog
    assembly: Assembly
    timing: RunTiming | None = dataclasses.field(default=None, compare=False, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """The metrics, the provenance and the perturbations of the run (the world it was
        measured in; ``{}`` for an ideal run), JSON-safe (non-finite numbers as None)."""
        out: dict[str, Any] = json_safe(self.metrics.to_dict())
        out["provenance"] = json_safe(self.log.provenance)
        out["perturbations"] = json_safe(self.log.perturbations)
        return out

    def judged_log(self) -> RunLog:
        """The log with the run's status (``metrics.status``) in place of the runner's.

        The runner records only how the loop ended (``"ok"``, ``"diverged at ..."``): a run
        that saturated or lost the object ends ``"ok"`` there. A saved log, a replay and a
        figure show the run's status, the one the summary, the tables and the exit code
        report; this is the log they take.
        """
        return dataclasses.replace(self.log, status=self.metrics.status)

    def __repr__(self) -> str:
        """Task, strategy, status and key figures (the log is in ``result.log``)."""
        from coop_qp.display import key_figures, shorten, strategy_name

        m = self.metrics
        status = m.status + (f": {shorten(m.status_detail, 60)}" if m.status_detail else "")
        return (
            f"RunResult(task={m.task!r}, strategy={strategy_name(m.controller, m.allocator)!r}, "
            f"status={status!r}, ticks={m.ticks}, {key_figures(m.to_dict())})"
        )

    def _repr_html_(self) -> str:
        """A notebook's view: the status and the metrics, per arm the torque ratios."""
        from coop_qp.display import html_table, metrics_rows_html, strategy_name

        m = self.metrics
        caption = f"{m.task}: {strategy_name(m.controller, m.allocator)}, {m.ticks} ticks"
        if m.status_detail:
            caption += f" ({m.status}: {m.status_detail})"
        arms = html_table(
            ["arm", "peak |tau|/limit", "joint", "rms |tau|/limit"],
            [
                [name, f"{a.peak_torque_ratio:.3f}", a.peak_joint, f"{a.rms_torque_ratio:.3f}"]
                for name, a in m.arms.items()
            ],
        )
        return metrics_rows_html([m.to_dict()], caption) + arms


def check_overrides(
    scenario: Scenario,
    controller: str | None = None,
    allocator: str | None = None,
    duration: float | None = None,
    labels: tuple[str, str, str] = ("controller", "allocator", "duration"),
) -> None:
    """Check the names and the duration that override a task's, before anything is built.

    Args:
        scenario: the task they apply to.
        controller, allocator: registry names, or None to keep the task's.
        duration: [s], or None to keep the task's.
        labels: how the messages name the three (the CLI gives its option names).

    Raises:
        OptionError: an unknown name (the message lists the known ones), a controller that
            cannot handle the task's number of arms, or a duration that is not positive and
            finite, shorter than one step or too long for the run log.
    """
    if controller is not None:
        try:
            entry = controller_entry(controller)
        except UnknownNameError as exc:
            raise OptionError(labels[0], str(exc)) from exc
        n = len(scenario.arms)
        if entry.max_arms is not None and n > entry.max_arms:
            raise OptionError(
                labels[0],
                f"the {controller!r} controller handles at most {entry.max_arms} arms, task "
                f"{scenario.name!r} has {n}; choose another controller.",
            )
    if allocator is not None:
        try:
            allocator_entry(allocator)
            check_allocator_use(controller or scenario.controller.type, allocator)
        except (UnknownNameError, AllocatorNotUsedError) as exc:
            raise OptionError(labels[1], str(exc)) from exc
    if duration is not None:
        try:
            tick_count(duration, scenario.dt)
        except ValueError as exc:
            raise OptionError(labels[2], str(exc)) from exc


def resolve_task(
    task: str | Path | Scenario, overrides: Mapping[str, Any] | None = None
) -> Scenario:
    """The scenario of ``task`` (a name, a path or a Scenario) with ``overrides`` set.

    A Scenario read from a file is read again with its own overrides and these (later ones
    win); one built without a file cannot take overrides.

    Raises:
        ScenarioError: see :func:`~coop_qp.scenario.task_file.load_scenario`.
        OptionError: overrides on a Scenario that has no file.
    """
    if not isinstance(task, Scenario):
        return load_scenario(task, overrides)
    if not overrides:
        return task
    if task.path is None:
        raise OptionError(
            "overrides",
            f"the scenario {task.name!r} was not read from a file; give the task by name or "
            f"path, or apply the overrides with load_scenario(path, overrides=...).",
        )
    return load_scenario(task.path, {**dict(task.overrides), **overrides})


def _plain(value: Any) -> Any:
    """Parameters as JSON-able values (dataclasses, enums and arrays unpacked)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, enum.Enum):
        return value.value
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return repr(value)


def provenance(assembly: Assembly, duration: float) -> dict[str, Any]:
    """What produced a run: task file (path and text) and the overrides set over it
    (dotted field: value), controller and allocator with their parameters, dt and duration
    [s], package and simulator versions, UTC time."""
    import mujoco
    import pinocchio

    from coop_qp.version import __version__

    sc = assembly.scenario
    allocator = getattr(assembly.controller, "allocator", None)
    text = None
    if sc.path is not None:
        try:
            text = Path(sc.path).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):
            text = None
    return {
        "task": sc.name,
        "task_file": str(sc.path) if sc.path is not None else None,
        "task_file_text": text,
        "overrides": {k: _plain(v) for k, v in sc.overrides},
        "controller": assembly.controller.name,
        "controller_params": _plain(assembly.params),
        "allocator": getattr(allocator, "name", None),
        "allocator_params": _plain(
            {k: v for k, v in vars(allocator).items() if not k.startswith("_")}
            if allocator is not None
            else {}
        ),
        "dt": sc.dt,
        "duration": duration,
        "coop_qp_version": __version__,
        "mujoco_version": mujoco.__version__,
        "pinocchio_version": pinocchio.__version__,
        "created_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }


def with_seed(scenario: Scenario, seed: int | None) -> Scenario:
    """The scenario with its ``[perturbations]`` seed replaced (None: unchanged).

    Raises:
        OptionError: ``seed`` is not a non-negative integer.
    """
    if seed is None:
        return scenario
    try:
        perturbations = scenario.perturbations.with_seed(seed)
    except ValueError as exc:
        raise OptionError("seed", str(exc)) from exc
    return dataclasses.replace(scenario, perturbations=perturbations)


def make_scene(assembly: Assembly) -> Scene:
    """The MuJoCo scene of an assembled task, with the true object."""
    sc = assembly.scenario
    return Scene(
        assembly.arms,
        sc.object,
        sc.object_pose.se3(),
        [a.grasp.se3() for a in sc.arms],
        timestep=sc.dt,
        pads=[a.pad for a in sc.arms],
    )


SCENE_CACHE_SIZE = 4
"""Scenes kept per thread by :func:`reused_scene`."""

_SCENES = threading.local()


def scene_key(assembly: Assembly) -> tuple[object, ...]:
    """What :func:`make_scene` builds a scene from, as exact values: the arms (definition,
    base, limits), the true object, its pose, the grasps and pads, the step."""
    sc = assembly.scenario
    obj = sc.object
    return (
        pickle.dumps(tuple(sc.arms)),
        tuple(r.key() for r in assembly.arms),
        obj.mass,
        np.asarray(obj.size).tobytes(),
        np.asarray(obj.com).tobytes(),
        np.asarray(obj.inertia).tobytes(),
        np.asarray(sc.object_pose.se3().homogeneous).tobytes(),
        tuple(np.asarray(a.grasp.se3().homogeneous).tobytes() for a in sc.arms),
        repr([a.pad for a in sc.arms]),
        sc.dt,
    )


def reused_scene(assembly: Assembly) -> Scene:
    """The scene of ``assembly``: one this thread built for the same team (same
    :func:`scene_key`), reset to the state a new one has (:meth:`Scene.reset`; a run on it
    logs the same arrays bit for bit, tested), else a new one, kept for the next run.

    A sweep, stress or campaign worker runs many trials of one team that differ only in
    their draws (the controllers' belief, noise, link masses, pushes): compiling MuJoCo's
    model is then a cost paid once. Per thread, so that threads of one process (a Dask
    worker's) never share one.
    """
    cache: dict[tuple[object, ...], Scene] | None = getattr(_SCENES, "cache", None)
    if cache is None:
        cache = _SCENES.cache = {}
    key = scene_key(assembly)
    scene = cache.get(key)
    if scene is not None:
        scene.reset()
        return scene
    scene = make_scene(assembly)
    if len(cache) >= SCENE_CACHE_SIZE:
        cache.pop(next(iter(cache)))
    cache[key] = scene
    return scene


def run(
    task: str | Path | Scenario = DEFAULT_TASK,
    controller: str | None = None,
    allocator: str | None = None,
    duration: float | None = None,
    observers: Sequence[RunObserver] = (),
    progress: bool = False,
    limits: StatusLimits | None = None,
    seed: int | None = None,
    overrides: Mapping[str, Any] | None = None,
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
        seed: the seed of every random draw of the task's ``[perturbations]`` (default:
            its ``seed``, else 0); a run is reproduced exactly from (task, strategy, seed).
        overrides: task fields to set over the file's, by dotted path (the paths of
            ``coop-qp stress --vary``; ``*`` for every entry of a list), e.g.
            ``{"object.mass": 3.5, "controller.kp": 200.0}``; the task with them is
            validated like a file (the same messages) and they are recorded in
            ``log.provenance["overrides"]``. ``--set FIELD=VALUE`` on the command line.

    Raises:
        OptionError: a bad ``controller``, ``allocator``, ``duration`` (see
            :func:`check_overrides`) or ``seed`` (:func:`with_seed`), before anything is
            simulated.
        ScenarioError: the task file is invalid or cannot be assembled, or an override is
            refused (the message names the field and the overrides).

    Returns:
        The metrics, the log and the assembled objects. A run that saturates, loses
        tracking, diverges or whose controller fails returns normally, with
        ``metrics.status`` (a :class:`~coop_qp.status.RunStatus` value) saying which, and
        ``metrics.status_detail`` why.
    """
    called = time.perf_counter()
    if not isinstance(task, Scenario):
        task = path_arg(task, "task")
    scenario = resolve_task(task, overrides)
    name_arg(controller, "controller")
    name_arg(allocator, "allocator")
    observers = observers_arg(observers)
    instance_arg(limits, (StatusLimits, type(None)), "limits", "a StatusLimits or None")
    check_overrides(scenario, controller, allocator, duration)
    scenario = with_seed(scenario, seed)
    perturbed = scenario.perturbations.active
    streams = RandomStreams.from_seed(scenario.perturbations.seed) if perturbed else None
    belief = None
    if streams is not None:
        scenario, belief = perturb_belief(scenario, streams)
    bar = None
    if progress:
        # From here to the first tick's end, a first run compiles the kernels (20-60 s).
        bar = _DeferredBar(int(round(scenario.duration / scenario.dt)), scenario.name)
    try:
        assembly = assemble(scenario, controller, allocator)
        scene = reused_scene(assembly)
    except BaseException:
        if bar is not None:
            bar.close()
        raise
    settings = LoopSettings(duration=scenario.duration if duration is None else duration)
    if bar is not None:
        bar.total = int(round(settings.duration / scenario.dt))
    world = None
    if streams is not None:
        ticks = tick_count(settings.duration, scenario.dt)
        world = PerturbedLoop(
            scenario.perturbations, streams, scene, ticks, reference=assembly.trajectory
        )
    alloc_name = getattr(getattr(assembly.controller, "allocator", None), "name", "") or ""
    loop_start = time.perf_counter()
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
            perturbations=world,
        )
    finally:
        loop_s = time.perf_counter() - loop_start
        if bar is not None:
            bar.close()
    log.provenance = provenance(assembly, settings.duration)
    if world is not None:
        log.perturbations = world.report(belief)
    metrics = compute_metrics(
        log, controller_report(log, assembly.params), limits or scenario.limits
    )
    timing = RunTiming(total_s=time.perf_counter() - called, loop_s=loop_s)
    return RunResult(metrics=metrics, log=log, assembly=assembly, timing=timing)


COMPILE_NOTICE_AFTER = 3.0
"""[s] without a first tick by then, the run says it is compiling the control kernels."""


class _DeferredBar:
    """A ``tqdm`` bar that starts after the first tick, so that the time before it (the
    kernels' compilation on a first run: 20-60 s) does not enter its rate and its ETA; if
    that takes longer than :data:`COMPILE_NOTICE_AFTER`, one line on stderr says why."""

    def __init__(self, total: int, desc: str) -> None:
        self.total = total
        self.desc = desc
        self.bar: Any = None
        self.done = 0
        self.notice = threading.Timer(COMPILE_NOTICE_AFTER, self._notice)
        self.notice.daemon = True
        self.notice.start()

    @staticmethod
    def _notice() -> None:
        from coop_qp.kernels import JIT

        if JIT:
            print(
                "compiling the control kernels (once; cached for later runs; 'coop-qp compile' "
                "compiles them all in parallel) ...",
                file=sys.stderr,
                flush=True,
            )

    def update(self, n: float | None = 1) -> bool | None:
        self.done += int(n or 0)
        if self.bar is None:
            self.notice.cancel()
            from tqdm import tqdm

            self.bar = tqdm(
                total=self.total, initial=self.done, unit="tick", desc=self.desc, leave=False
            )
            return None
        return self.bar.update(n)  # type: ignore[no-any-return]

    def close(self) -> None:
        self.notice.cancel()
        if self.bar is not None:
            self.bar.close()
