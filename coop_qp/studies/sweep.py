"""Sweeps: one task, one numeric field varied, several strategies; every run in a store.

The pieces that ``coop-qp sweep``, ``coop-qp stress`` and ``coop-qp compare`` share: the
strategies of a task (an allocator under an allocating controller, or a controller that
does not allocate), the parsing of values and ranges given on the command line, the
override of one dotted field of a task, and :func:`execute`, which runs one point from
plain data (task content, field, value, controller, allocator) so that it can be sent to a
worker process or a cluster: MuJoCo and Pinocchio objects are built where the run happens.
Finished runs go to a :class:`~coop_qp.studies.store.RunStore` (append, lock, resume).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from coop_qp.allocators.registry import allocator_entry, allocator_registry
from coop_qp.arguments import instance_arg, numbers_arg, path_arg
from coop_qp.bounds import MAX_VALUES
from coop_qp.controllers.registry import controller_entry
from coop_qp.exceptions import CoopQPError, SweepSpecError
from coop_qp.scenario.overrides import apply_overrides, check_field, set_number
from coop_qp.scenario.task_file import Scenario, find_task, parse_scenario, read_task_data
from coop_qp.status import RunStatus, StatusLimits
from coop_qp.studies.store import RunStore, content_hash, run_key
from coop_qp.studies.workers import Dispatcher, open_executor

if TYPE_CHECKING:
    from coop_qp.api import RunResult

VALUES_HELP = "give a:b:n (n values from a to b, e.g. 1:6:6) or v1,v2,... (e.g. 1,2.5,4)"


# --- strategies -----------------------------------------------------------------------


@dataclass(frozen=True)
class Strategy:
    """One way of sharing the load: an allocator under a controller, or a controller alone.

    Attributes:
        controller: the controller type.
        allocator: the allocator (None for a controller that does not allocate).
        name: how tables and files call it: the allocator, or the controller.
    """

    controller: str
    allocator: str | None
    name: str


def split_names(text: str | None) -> list[str] | None:
    """``"a,b"`` -> ``["a", "b"]``; None -> None (the default).

    Raises:
        SweepSpecError: an empty name (``""``, ``","``, ``"a,,b"``).
    """
    if text is None:
        return None
    names = [n.strip() for n in text.split(",")]
    if not all(names):
        raise SweepSpecError(
            "name list", text, "has an empty name; give names separated by ',', e.g. alpha,equal."
        )
    return names


def name_list(value: object, what: str) -> list[str] | None:
    """Strategy names given to the Python API: None, ``"a,b"`` or a sequence of strings.

    Raises:
        SweepSpecError: another type, or an empty name.
    """
    if value is None:
        return None
    if isinstance(value, str):
        return split_names(value)
    if isinstance(value, list | tuple) and all(isinstance(v, str) for v in value):
        if not value:
            raise SweepSpecError(what, "[]", "is empty; give names or None for the default.")
        return split_names(",".join(value))
    raise SweepSpecError(
        what, repr(value), "must be a list of names, a comma-separated string or None."
    )


def resolve_strategies(
    scenario: Scenario,
    controllers: Sequence[str] | None = None,
    allocators: Sequence[str] | None = None,
    every_allocator: bool = True,
) -> list[Strategy]:
    """The strategies to run, every name checked before anything runs.

    Args:
        scenario: the task (its controller is the default).
        controllers: controller types (default: the task's).
        allocators: allocators for the controllers that allocate (default: every registered
            allocator if ``every_allocator``, else the task's).
        every_allocator: what ``allocators=None`` means.

    Raises:
        UnknownNameError: a controller or allocator name is not registered.
        SweepSpecError: allocators were given but no controller allocates.
    """
    controllers = name_list(controllers, "controllers")
    allocators = name_list(allocators, "allocators")
    ctrl_names = list(controllers) if controllers else [scenario.controller.type]
    entries = [controller_entry(c) for c in ctrl_names]
    if allocators:
        for a in allocators:
            allocator_entry(a)
        if not any(e.uses_allocator for e in entries):
            raise SweepSpecError(
                "--allocators",
                ",".join(allocators),
                f"none of the controllers ({', '.join(ctrl_names)}) shares the load through an "
                f"allocator; add --controllers augmented_object.",
            )
    if allocators:
        alloc_names = list(allocators)
    elif every_allocator:
        alloc_names = list(allocator_registry())
    else:
        alloc_names = [scenario.controller.allocator]
    out: list[Strategy] = []
    allocating = [e for e in entries if e.uses_allocator]
    controller_names = {e.name for e in entries if not e.uses_allocator}
    for e in entries:
        if e.uses_allocator:
            for a in alloc_names:
                # "qp" is both an allocator and a controller: the allocator is then named
                # with its controller, as when several controllers allocate.
                plain = len(allocating) == 1 and a not in controller_names
                out.append(Strategy(e.name, a, a if plain else f"{e.name}/{a}"))
        else:
            out.append(Strategy(e.name, None, e.name))
    names = [s.name for s in out]
    if len(set(names)) != len(names):
        raise SweepSpecError("strategies", ",".join(names), "a strategy is named twice.")
    return out


# --- values and fields ------------------------------------------------------------------


def _number(what: str, given: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise SweepSpecError(what, given, f"{text.strip()!r} is not a number.") from None
    if not math.isfinite(value):
        raise SweepSpecError(what, given, f"{text.strip()!r} is not a finite number.")
    return value


def parse_values(text: str) -> list[float]:
    """``a:b:n`` (n values from a to b, ends included) or ``v1,v2,...``.

    Raises:
        SweepSpecError: empty, not numbers, a count that is not a whole number >= 2.
    """
    if not text.strip():
        raise SweepSpecError("values", text, f"is empty; {VALUES_HELP}.")
    if ":" in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise SweepSpecError(
                "values", text, "a:b:n needs three parts (from:to:count), e.g. 1:6:6."
            )
        a, b = _number("values", text, parts[0]), _number("values", text, parts[1])
        n = _number("values", text, parts[2])
        if n != int(n) or not 2 <= n <= MAX_VALUES:
            raise SweepSpecError(
                "values",
                text,
                f"the count {parts[2].strip()} must be a whole number from 2 to {MAX_VALUES}.",
            )
        return [float(x) for x in np.linspace(a, b, int(n))]
    items = text.split(",")
    if len(items) > MAX_VALUES:
        raise SweepSpecError("values", text[:40] + "...", f"more than {MAX_VALUES} values.")
    return [_number("values", text, v) for v in items]


def parse_vary(text: str) -> tuple[str, float, float]:
    """``FIELD=LO:HI`` -> (field, lo, hi), with lo < hi.

    Raises:
        SweepSpecError: no ``=``, not two numbers, or ``LO >= HI``.
    """
    example = "give FIELD=LO:HI, e.g. object.mass=1:12"
    field, sep, rng = text.partition("=")
    if not sep or not field.strip():
        raise SweepSpecError("--vary", text, f"{example}.")
    parts = rng.split(":")
    if len(parts) != 2:
        raise SweepSpecError("--vary", text, f"the range must be LO:HI; {example}.")
    lo, hi = (_number("--vary", text, p) for p in parts)
    if not lo < hi:
        raise SweepSpecError("--vary", text, f"LO ({lo:g}) must be below HI ({hi:g}).")
    return field.strip(), lo, hi


def override(data: dict[str, Any], field: str, value: float, path: str | Path) -> dict[str, Any]:
    """A copy of a parsed task with the number at ``field`` set to ``value``
    (:func:`coop_qp.scenario.overrides.set_number`, the one home of dotted fields)."""
    return set_number(data, field, value, path)


def load_task_data(
    task: str | Path, overrides: Mapping[str, Any] | None = None
) -> tuple[Path, dict[str, Any]]:
    """The path and parsed TOML of a task given by name or path, with ``overrides``
    (dotted field: value, as ``--set``) applied and the result validated as a task.

    Raises:
        ScenarioError: the file cannot be read, or the task with the overrides is invalid.
    """
    path = find_task(task)
    data = read_task_data(path)
    if overrides:
        data = apply_overrides(data, overrides, path)
        parse_scenario(data, path, overrides)  # the reader's messages, naming the overrides
    return path, data


# --- one run from plain data ---------------------------------------------------------------


@dataclass(frozen=True)
class RunSpec:
    """One run as plain, picklable data: what a worker needs to build and run it.

    Attributes:
        task_data: the parsed task file.
        task_path: where it came from (for messages).
        field: the dotted field varied ("" for none).
        value: its value (ignored when ``field`` is "").
        controller, allocator: the strategy (None: the task's).
        duration: override of the task's duration [s] (None: the task's).
        limits: thresholds of the status (None: the task's ``[limits]``).
        strategy: the strategy's name, recorded with the run.
        seed: the seed of the task's ``[perturbations]`` (None: the task's); part of the
            key (only when given, so that the keys of runs without one are unchanged).
        overrides: the (dotted field, value) pairs already set in ``task_data`` (``--set``),
            recorded with the run and named in its error messages.
    """

    task_data: dict[str, Any]
    task_path: str
    field: str
    value: float
    controller: str | None
    allocator: str | None
    duration: float | None = None
    limits: StatusLimits | None = None
    strategy: str = ""
    seed: int | None = None
    overrides: tuple[tuple[str, Any], ...] = ()

    @property
    def task_hash(self) -> str:
        return content_hash(self.task_data)

    @property
    def key(self) -> str:
        settings = {
            "duration": self.duration,
            "limits": self.limits.to_dict() if self.limits else None,
        }
        if self.seed is not None:
            settings["seed"] = self.seed
        return run_key(
            self.task_hash, self.field, self.value, self.controller, self.allocator, settings
        )

    def scenario(self) -> Scenario:
        data = (
            override(self.task_data, self.field, self.value, self.task_path)
            if self.field
            else self.task_data
        )
        return parse_scenario(data, self.task_path, dict(self.overrides))

    def run(self) -> RunResult:
        """Simulate this run (:func:`coop_qp.run`); returns its ``RunResult``.

        Raises:
            CoopQPError: the point cannot be built (a bad value, an unreachable grasp).
        """
        from coop_qp.api import run

        return run(
            self.scenario(),
            controller=self.controller,
            allocator=self.allocator,
            duration=self.duration,
            limits=self.limits,
            seed=self.seed,
        )


def execute(spec: RunSpec) -> dict[str, Any]:
    """Run one point; a point that cannot be built (a bad value, an unreachable grasp) gives
    a record with status ``invalid`` and the error, so a sweep goes on.

    The record's ``timing`` says where the run went and what it cost there: ``pid`` (the
    worker process), ``run_s`` (this call [s]) and ``loop_s`` (its closed loop [s]; 0 for
    an invalid point); campaigns sum them (:class:`~coop_qp.studies.campaign.CampaignTiming`).
    """
    called = time.perf_counter()
    record: dict[str, Any] = {
        "store_key": spec.key,
        "task_hash": spec.task_hash,
        "sweep_field": spec.field,
        "sweep_value": spec.value,
        "strategy": spec.strategy,
        "requested_controller": spec.controller,
        "requested_allocator": spec.allocator,
        "seed": spec.seed,
        "overrides": dict(spec.overrides),
    }
    try:
        result = spec.run()
    except CoopQPError as exc:
        return {
            **record,
            "controller": spec.controller or "",
            "allocator": spec.allocator or "",
            "status": RunStatus.INVALID.value,
            "status_detail": str(exc),
            "timing": _timing(called, 0.0),
        }
    out = {**record, **result.metrics.to_dict()}
    if result.log.perturbations:
        out["perturbations"] = result.log.perturbations
    out["timing"] = _timing(called, result.timing.loop_s if result.timing else 0.0)
    return out


def _timing(called: float, loop_s: float) -> dict[str, Any]:
    return {"pid": os.getpid(), "run_s": time.perf_counter() - called, "loop_s": loop_s}


# --- sweep ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SweepResult:
    """The records of one sweep (in the order of its points) and how many ran now."""

    field: str
    records: list[dict[str, Any]]
    new: int
    cached: int

    def __repr__(self) -> str:
        """The field, how many runs and their statuses (the rows are in ``records``)."""
        statuses: dict[str, int] = {}
        for r in self.records:
            statuses[str(r.get("status"))] = statuses.get(str(r.get("status")), 0) + 1
        counts = ", ".join(f"{n} {s}" for s, n in statuses.items())
        return (
            f"SweepResult(field={self.field!r}, {len(self.records)} runs ({self.new} new, "
            f"{self.cached} cached): {counts or 'none'})"
        )

    def _repr_html_(self) -> str:
        """One row per run: the value, the strategy, the status and the key metrics."""
        from coop_qp.display import metrics_rows_html

        rows = [
            {**r, "strategy": f"{r.get('strategy', '')} @ {r.get('sweep_value')}"}
            for r in self.records
        ]
        return metrics_rows_html(rows, f"sweep of {self.field}: {len(self.records)} runs")


def run_sweep(
    task: str | Path,
    field: str,
    values: Sequence[float],
    store: str | Path,
    controllers: Sequence[str] | None = None,
    allocators: Sequence[str] | None = None,
    duration: float | None = None,
    limits: StatusLimits | None = None,
    workers: int | None = 1,
    cluster: str | None = None,
    progress: bool = True,
    run_fn: Callable[[RunSpec], dict[str, Any]] = execute,
    seed: int | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> SweepResult:
    """Run every (value, strategy) point not yet in ``store``; return this sweep's records.

    Args:
        task: a task name or path.
        field: the dotted field to vary, e.g. ``object.mass`` [its unit].
        values: the values of the field.
        store: the JSON-lines store (created; rerun the same sweep to resume).
        controllers: the controller types (default: the task's).
        allocators: the allocators of the allocating controllers (default: the task's).
        duration: override of the task's duration [s].
        limits: thresholds of the status (default: the task's).
        workers: worker processes (1: in this process; None: every core).
        cluster: a Dask scheduler address to send the runs to instead.
        progress: show a progress bar.
        run_fn: what runs a point (in this process only; for tests).
        seed: the seed of the task's ``[perturbations]`` (None: the task's).
        overrides: task fields set over the file's before the sweep, by dotted path (see
            :func:`coop_qp.run`); ``field`` is varied over them.
    """
    field = instance_arg(field, str, "field", "a dotted field name (a str)")
    values = parse_values(values) if isinstance(values, str) else numbers_arg(values, "values")
    store = path_arg(store, "store")
    path, data = load_task_data(task, overrides)
    check_field(data, field, path)
    scenario = parse_scenario(data, path, overrides)
    from coop_qp.api import check_overrides, with_seed

    check_overrides(scenario, duration=duration)
    with_seed(scenario, seed)  # checks it
    strategies = resolve_strategies(scenario, controllers, allocators, every_allocator=False)
    specs = [
        RunSpec(
            data,
            str(path),
            field,
            float(v),
            s.controller,
            s.allocator,
            duration,
            limits,
            s.name,
            seed,
            tuple((overrides or {}).items()),
        )
        for v in values
        for s in strategies
    ]
    bar = _bar(len(specs), f"sweep {field}") if progress else None
    results: dict[str, dict[str, Any]] = {}
    try:
        with open_executor(workers, cluster) as (executor, _):
            dispatcher = Dispatcher(RunStore(store), executor, run_fn, bar)
            for spec in specs:
                dispatcher.submit(spec)
            while batch := dispatcher.next_done():
                for spec, record in batch:
                    results[spec.key] = record
    finally:
        if bar is not None:
            bar.close()
    return SweepResult(field, [results[s.key] for s in specs], dispatcher.new, dispatcher.cached)


def _bar(total: int, desc: str) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, unit="run", desc=desc, dynamic_ncols=True)


def read_sweep(store: str | Path) -> list[dict[str, Any]]:
    """Every complete record of a store, in the order written."""
    return list(RunStore(store).records().values())
