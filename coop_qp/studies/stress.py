"""``coop-qp stress``: push each strategy along one task field until its run stops being ok.

For each strategy a search over ``[lo, hi]`` finds the largest value (``Direction.UP``; the
smallest with ``DOWN``) at which the run is ``ok``, to a tolerance, and which criterion
(:class:`~coop_qp.status.RunStatus`) failed just beyond it. With ``W`` runs executing at
once and ``S`` strategies, each round of a strategy's search evaluates
``m = max(1, W // S)`` evenly spaced interior points of its bracket (a bisection for
``m = 1``), so the bracket shrinks ``m + 1`` times per round and every worker has work; the
points depend only on the results (not on timing), so a resumed search asks for the same
points and the store serves them. The search assumes one threshold: past the first failing
value it does not look for ok values again. ``grid`` records the metrics at evenly spaced
values instead and reads the limit off them.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from coop_qp.api import check_overrides, with_seed
from coop_qp.arguments import instance_arg, path_arg
from coop_qp.bounds import MAX_VALUES, check_count
from coop_qp.exceptions import SweepSpecError
from coop_qp.scenario.task_file import parse_scenario
from coop_qp.status import RunStatus, StatusLimits
from coop_qp.studies.store import RunStore
from coop_qp.studies.sweep import (
    RunSpec,
    Strategy,
    check_field,
    execute,
    load_task_data,
    resolve_strategies,
)
from coop_qp.studies.workers import Dispatcher, open_executor

NOT_BOUND = "none"  # bound_by of a strategy that is ok over the whole range
MIN_RELATIVE_TOL = 1e-9  # finest tolerance, relative to the range (values have 12 digits)
OK = RunStatus.OK.value


class Direction(enum.StrEnum):
    """Which end of the range is hard: UP looks for the largest ok value, DOWN the smallest."""

    UP = "up"
    DOWN = "down"


@dataclass
class _Search:
    """The bracket of one strategy, in ``s`` in [0, 1] from the easy end to the hard end."""

    strategy: Strategy
    evaluated: dict[float, dict[str, Any]] = field(default_factory=dict)
    waiting: int = 0
    done: bool = False
    s_ok: float | None = None  # hardest point known ok with every easier evaluated point ok
    s_fail: float | None = None  # easiest evaluated failing point

    def update(self) -> None:
        self.s_ok, self.s_fail = None, None
        for s in sorted(self.evaluated):
            if self.evaluated[s].get("status") != OK:
                self.s_fail = s
                break
            self.s_ok = s


@dataclass(frozen=True)
class StressResult:
    """What ``coop-qp stress`` found.

    Attributes:
        task: the task's name.
        field: the varied field; lo, hi: its range; direction: which end is hard.
        tolerance: the bracket width at which a search stops [unit of the field].
        limits: per strategy, the hardest value at which the run is ok (None: not ok even
            at the easy end).
        bound_by: per strategy, the status just beyond the limit (``"none"``: ok everywhere).
        runs: every run record (store rows), in the order they finished.
    """

    task: str
    field: str
    lo: float
    hi: float
    direction: Direction
    tolerance: float
    limits: dict[str, float | None]
    bound_by: dict[str, str]
    runs: list[dict[str, Any]]
    status_limits: StatusLimits = StatusLimits()  # the thresholds the statuses used
    new: int = 0
    cached: int = 0

    def to_dict(self) -> dict[str, Any]:
        """``{"field", "limits", "bound_by", "runs"}`` and the range, as ``--json`` writes."""
        return {
            "task": self.task,
            "field": self.field,
            "range": [self.lo, self.hi],
            "direction": self.direction.value,
            "tolerance": self.tolerance,
            "limits": dict(self.limits),
            "bound_by": dict(self.bound_by),
            "runs": list(self.runs),
        }

    def to_frame(self) -> Any:
        """The runs as a pandas DataFrame (nested metrics flattened with dots)."""
        from coop_qp.studies.workers import import_pandas

        return import_pandas().json_normalize(self.runs)

    def table(self) -> str:
        """The summary table: the limit and what bound it, per strategy."""
        hard = "largest" if self.direction is Direction.UP else "smallest"
        title = f"{hard} ok {self.field}"
        shown = {
            name: f"{value:.4g}" if value is not None else f"not ok at {self._easy():g}"
            for name, value in self.limits.items()
        }
        w_name = max([len("strategy"), *map(len, shown)])
        w_value = max([len(title), *map(len, shown.values())])
        header = f"{'strategy':<{w_name}}  {title:>{w_value}}  bound by"
        lines = [header, "-" * len(header)]
        for name, value in shown.items():
            lines.append(f"{name:<{w_name}}  {value:>{w_value}}  {self.bound_by[name]}")
        return "\n".join(lines)

    def _easy(self) -> float:
        return self.lo if self.direction is Direction.UP else self.hi

    def __repr__(self) -> str:
        """The field, its range and each strategy's limit (the runs are in ``runs``)."""
        from coop_qp.display import shorten

        found = ", ".join(
            f"{name} {'-' if v is None else f'{v:.4g}'} ({self.bound_by[name]})"
            for name, v in self.limits.items()
        )
        return shorten(
            f"StressResult(task={self.task!r}, field={self.field!r}, range=[{self.lo:g}, "
            f"{self.hi:g}] {self.direction.value}, {len(self.runs)} runs, limits: {found})",
            400,
        )

    def _repr_html_(self) -> str:
        """The summary table: per strategy the limit and what bound it."""
        from coop_qp.display import html_table

        hard = "largest" if self.direction is Direction.UP else "smallest"
        rows = [
            [name, "-" if v is None else f"{v:.4g}", self.bound_by[name]]
            for name, v in self.limits.items()
        ]
        caption = (
            f"{self.task}: {self.field} over [{self.lo:g}, {self.hi:g}], {len(self.runs)} runs"
        )
        return html_table(["strategy", f"{hard} ok {self.field}", "bound by"], rows, caption)


def _value(lo: float, hi: float, direction: Direction, s: float) -> float:
    easy, hard = (lo, hi) if direction is Direction.UP else (hi, lo)
    return float(f"{easy + s * (hard - easy):.12g}")


def stress(
    task: str | Path,
    field: str,
    lo: float,
    hi: float,
    store: str | Path,
    controllers: list[str] | None = None,
    allocators: list[str] | None = None,
    direction: Direction | str = Direction.UP,
    tolerance: float | None = None,
    grid: int | None = None,
    duration: float | None = None,
    limits: StatusLimits | None = None,
    workers: int | None = None,
    cluster: str | None = None,
    progress: bool = True,
    run_fn: Callable[[RunSpec], dict[str, Any]] = execute,
    seed: int | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> StressResult:
    """Find, per strategy, the hardest value of ``field`` in [lo, hi] at which a run is ok.

    Args:
        task: a task name or path.
        field: a dotted numeric field (``object.mass``, ``trajectory.time``,
            ``object.com.0``, ``robots.1.base.xyz.0``) [its unit].
        lo: the easy end of the range when ``direction`` is up, the hard end when down.
        hi: the other end of the range, ``lo < hi``.
        store: the JSON-lines store of runs (rerun to resume).
        controllers: controller types (default: the task's).
        allocators: allocators for allocating controllers (default: every registered one).
        direction: ``up``: the hard end is ``hi``; ``down``: it is ``lo``.
        tolerance: stop when the bracket is this narrow (default: 1 % of the range).
        grid: evaluate this many evenly spaced values instead of searching.
        duration: override of the task's duration [s].
        limits: status thresholds (default: the task's).
        workers: worker processes (None: every core; 1: this process).
        cluster: a Dask scheduler address (``tcp://...``) to run on instead.
        progress: show a progress bar with the time left.
        run_fn: what runs a point (must be picklable for a pool or a cluster; for tests).
        seed: the seed of the task's ``[perturbations]`` (None: the task's); every strategy
            and every point sees the same draws.
        overrides: task fields set over the file's before the search, by dotted path (see
            :func:`coop_qp.run`); ``field`` is varied over them.

    Raises:
        ScenarioError: the field is not a number of the task.
        UnknownNameError: a strategy name is unknown.
        SweepSpecError: a bad range, tolerance or grid.
    """
    try:
        direction = Direction(direction)
    except ValueError:
        raise SweepSpecError("direction", str(direction), "must be 'up' or 'down'.") from None
    for name, x in (("lo", lo), ("hi", hi)):
        if isinstance(x, bool) or not isinstance(x, int | float):
            raise SweepSpecError("range", repr(x), f"{name} must be a number.")
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise SweepSpecError("range", f"{lo}:{hi}", "LO must be a finite number below HI.")
    if tolerance is not None and (
        isinstance(tolerance, bool) or not isinstance(tolerance, int | float)
    ):
        raise SweepSpecError("--tol", repr(tolerance), "must be a positive number.")
    tol = (hi - lo) / 100 if tolerance is None else float(tolerance)
    if not (math.isfinite(tol) and tol > 0):
        raise SweepSpecError("--tol", str(tolerance), "must be a positive number.")
    finest = (hi - lo) * MIN_RELATIVE_TOL
    if tol < finest * (1 - 1e-9):
        raise SweepSpecError(
            "--tol",
            f"{tol:g}",
            f"is finer than the {finest:.3g} that values written with 12 significant digits "
            f"resolve over {lo:g}:{hi:g} (a billionth of the range); give at least that.",
        )
    if grid is not None:
        grid = check_count("--grid", grid, 2, MAX_VALUES)
    field = instance_arg(field, str, "field", "a dotted field name (a str)")
    store = path_arg(store, "store")
    path, data = load_task_data(task, overrides)
    check_field(data, field, path)
    scenario = parse_scenario(data, path, overrides)
    check_overrides(scenario, duration=duration)
    with_seed(scenario, seed)  # checks it
    strategies = resolve_strategies(scenario, controllers, allocators)
    searches = {s.name: _Search(s) for s in strategies}
    runs: list[dict[str, Any]] = []

    with open_executor(workers, cluster) as (executor, capacity):
        m = max(1, capacity // len(strategies))
        if grid is not None:
            first = [i / (grid - 1) for i in range(grid)]
            total = grid * len(strategies)
        else:
            first = sorted({0.0, 1.0, *(i / (m + 1) for i in range(1, m + 1))})
            rounds = max(0, math.ceil(math.log((hi - lo) / tol) / math.log(m + 1)) - 1)
            total = len(strategies) * (len(first) + rounds * m)
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=total, unit="run", desc=f"stress {field}", dynamic_ncols=True)
        dispatcher = Dispatcher(RunStore(store), executor, run_fn, bar)
        specs: dict[str, tuple[str, float]] = {}

        def submit(search: _Search, points: list[float]) -> None:
            values = {_value(lo, hi, direction, x) for x in search.evaluated}
            if any(_value(lo, hi, direction, x) in values for x in points):
                search.done = True  # the bracket is as narrow as the values can be written
                return
            for s in points:
                v = _value(lo, hi, direction, s)
                spec = RunSpec(
                    data,
                    str(path),
                    field,
                    v,
                    search.strategy.controller,
                    search.strategy.allocator,
                    duration,
                    limits,
                    search.strategy.name,
                    seed,
                    tuple((overrides or {}).items()),
                )
                specs[spec.key] = (search.strategy.name, s)
                search.waiting += 1
                dispatcher.submit(spec)

        try:
            for search in searches.values():
                submit(search, first)
            while batch := dispatcher.next_done():
                for spec, record in batch:
                    name, s = specs[spec.key]
                    search = searches[name]
                    search.evaluated[s] = record
                    search.waiting -= 1
                    runs.append(record)
                    if search.waiting == 0:
                        _next_round(search, m, (hi - lo), tol, grid is not None, submit)
                if bar is not None:
                    planned = sum(len(x.evaluated) + x.waiting for x in searches.values())
                    if all(x.done for x in searches.values()) or planned > bar.total:
                        bar.total = planned
                        bar.refresh()
        finally:
            if bar is not None:
                bar.close()

    out_limits: dict[str, float | None] = {}
    bound_by: dict[str, str] = {}
    for name, search in searches.items():
        search.update()
        out_limits[name] = None if search.s_ok is None else _value(lo, hi, direction, search.s_ok)
        if search.s_fail is None:
            bound_by[name] = NOT_BOUND
        else:
            bound_by[name] = str(search.evaluated[search.s_fail].get("status"))
    return StressResult(
        task=scenario.name,
        field=field,
        lo=lo,
        hi=hi,
        direction=direction,
        tolerance=tol,
        limits=out_limits,
        bound_by=bound_by,
        runs=runs,
        status_limits=limits or scenario.limits,
        new=dispatcher.new,
        cached=dispatcher.cached,
    )


def _next_round(
    search: _Search,
    m: int,
    width: float,
    tol: float,
    is_grid: bool,
    submit: Callable[[_Search, list[float]], None],
) -> None:
    """After a round: stop, or submit ``m`` points evenly inside the bracket."""
    search.update()
    if is_grid or search.s_fail is None or search.s_ok is None:
        search.done = True  # a grid is one round; ok everywhere; or not ok at the easy end
        return
    if (search.s_fail - search.s_ok) * width <= tol * (1 + 1e-9):
        search.done = True
        return
    a, b = search.s_ok, search.s_fail
    points = [float(x) for x in np.linspace(a, b, m + 2)[1:-1]]
    submit(search, points)
