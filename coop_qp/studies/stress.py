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

Under uncertainty (``trials=N``, ``success=P``): every point is N runs, trial ``k`` on the
seed ``base + k`` of the task's ``[perturbations]`` (the same N worlds at every value and for
every strategy: common random numbers), and a point counts as ok when at least a fraction
``P`` of its N trials is ok. Because the worlds are the same at every value, the success
rate of a point is the fraction of these N worlds whose own threshold lies beyond the value:
it does not jitter from one value to the next as N fresh draws would, and it is monotone
when each world has one threshold, so the search stays a bisection. What remains uncertain
is which N worlds were drawn; the result reports the Wilson 95 % interval of the rate at the
limit (and at the first value that failed).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from dataclasses import field as dataclass_field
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
    trials_at: dict[float, list[dict[str, Any]]] = field(default_factory=dict)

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
        trials: runs per point (1: one run, its status decides).
        success: the fraction of a point's trials that must be ok for the point to be ok.
        rates: with trials, per strategy ``{"limit": point, "beyond": point}``, each point
            ``{"value", "successes", "trials", "success_rate", "success_low",
            "success_high"}`` (Wilson 95 %) or None; empty without trials.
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
    trials: int = 1
    success: float = 1.0
    rates: dict[str, dict[str, dict[str, Any] | None]] = dataclass_field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """``{"field", "limits", "bound_by", "runs"}`` and the range, as ``--json`` writes
        (with ``trials``, ``success`` and ``rates`` under uncertainty)."""
        out = {
            "task": self.task,
            "field": self.field,
            "range": [self.lo, self.hi],
            "direction": self.direction.value,
            "tolerance": self.tolerance,
            "limits": dict(self.limits),
            "bound_by": dict(self.bound_by),
            "runs": list(self.runs),
        }
        if self.rates:
            out.update(trials=self.trials, success=self.success, rates=dict(self.rates))
        return out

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
        w_bound = max([len("bound by"), *map(len, self.bound_by.values())]) if self.rates else 0
        header = f"{'strategy':<{w_name}}  {title:>{w_value}}  {'bound by':<{w_bound}}"
        if self.rates:
            header += "  ok trials at the limit [95 % CI]; beyond it"
        header = header.rstrip()
        lines = [header, "-" * len(header)]
        for name, value in shown.items():
            line = f"{name:<{w_name}}  {value:>{w_value}}  {self.bound_by[name]:<{w_bound}}"
            if self.rates:
                at = self.rates[name]
                line += f"  {_rate_text(at.get('limit'))}; {_rate_text(at.get('beyond'))}"
            lines.append(line.rstrip())
        if self.rates:
            lines.append(
                f"ok: at least {100 * self.success:g} % of {self.trials} trials ok (the same "
                f"{self.trials} seeded worlds at every value)"
            )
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


def _rate_text(point: dict[str, Any] | None) -> str:
    if point is None:
        return "-"
    return (
        f"{point['successes']}/{point['trials']} at {point['value']:.4g} "
        f"[{100 * point['success_low']:.0f}, {100 * point['success_high']:.0f} %]"
    )


def point_record(records: list[dict[str, Any]], value: float, success: float) -> dict[str, Any]:
    """The record of a point of N trials: ``ok`` when at least ``success`` of them are ok,
    else the most frequent failure (the most severe on a tie); the counts and the Wilson
    95 % interval of the rate."""
    from coop_qp.status import SEVERITY
    from coop_qp.studies.statistics import wilson_interval

    ok = sum(r.get("status") == OK for r in records)
    n = len(records)
    failures: dict[str, int] = {}
    for r in records:
        if r.get("status") != OK:
            failures[str(r.get("status"))] = failures.get(str(r.get("status")), 0) + 1
    rank = {st.value: k for k, st in enumerate(SEVERITY)}
    if ok >= success * n * (1 - 1e-12) or not failures:
        status = OK
    else:
        status = min(failures, key=lambda st: (-failures[st], rank.get(st, len(rank))))
    ci = wilson_interval(ok, n)
    return {
        "status": status,
        "value": value,
        "successes": ok,
        "trials": n,
        "success_rate": ok / n,
        "success_low": ci.low,
        "success_high": ci.high,
    }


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
    trials: int | None = None,
    success: float | None = None,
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
            and every point sees the same draws. With ``trials``, the base seed: trial k
            uses ``seed + k``.
        overrides: task fields set over the file's before the search, by dotted path (see
            :func:`coop_qp.run`); ``field`` is varied over them.
        trials: runs per point, on the seeds ``base + k`` (None: one run per point, as
            without uncertainty); see the module docstring.
        success: with ``trials``, the fraction in (0, 1] of a point's trials that must be
            ok (default 1: every trial).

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
    if success is not None and trials is None:
        raise SweepSpecError("--success", repr(success), "needs --trials N (runs per point).")
    n_trials = 1 if trials is None else check_count("--trials", trials, 1, MAX_VALUES)
    if success is None:
        p_success = 1.0
    elif (
        isinstance(success, bool)
        or not isinstance(success, int | float)
        or not (0.0 < success <= 1.0)
    ):
        raise SweepSpecError(
            "--success", repr(success), "must be a fraction above 0 and at most 1, e.g. 0.95."
        )
    else:
        p_success = float(success)
    field = instance_arg(field, str, "field", "a dotted field name (a str)")
    store = path_arg(store, "store")
    path, data = load_task_data(task, overrides)
    check_field(data, field, path)
    scenario = parse_scenario(data, path, overrides)
    check_overrides(scenario, duration=duration)
    base = with_seed(scenario, seed).perturbations.seed  # checks it
    strategies = resolve_strategies(scenario, controllers, allocators)
    seeds: list[int | None] = [seed] if trials is None else [base + k for k in range(n_trials)]
    searches = {s.name: _Search(s) for s in strategies}
    runs: list[dict[str, Any]] = []

    with open_executor(workers, cluster) as (executor, capacity):
        m = max(1, capacity // len(strategies))
        if grid is not None:
            first = [i / (grid - 1) for i in range(grid)]
            total = grid * len(strategies) * len(seeds)
        else:
            first = sorted({0.0, 1.0, *(i / (m + 1) for i in range(1, m + 1))})
            rounds = max(0, math.ceil(math.log((hi - lo) / tol) / math.log(m + 1)) - 1)
            total = len(strategies) * (len(first) + rounds * m) * len(seeds)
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
                search.trials_at[s] = []
                for trial_seed in seeds:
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
                        trial_seed,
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
                    search.trials_at[s].append(record)
                    if trials is None:
                        search.evaluated[s] = record
                    elif len(search.trials_at[s]) == n_trials:
                        v = _value(lo, hi, direction, s)
                        search.evaluated[s] = point_record(search.trials_at[s], v, p_success)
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
    rates: dict[str, dict[str, dict[str, Any] | None]] = {}
    if trials is not None:
        for name, search in searches.items():
            rates[name] = {
                where: None
                if at is None
                else {k: v for k, v in search.evaluated[at].items() if k != "status"}
                for where, at in (("limit", search.s_ok), ("beyond", search.s_fail))
            }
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
        trials=n_trials,
        success=p_success,
        rates=rates,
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
