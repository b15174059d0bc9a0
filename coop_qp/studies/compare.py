"""``coop-qp compare``: every load-sharing strategy on the same task, side by side."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from coop_qp.api import RunResult, check_overrides, resolve_task, run, with_seed
from coop_qp.exceptions import CoopQPError
from coop_qp.metrics import path_footnote, record_compiled
from coop_qp.scenario.task_file import DEFAULT_TASK, Scenario
from coop_qp.status import RunStatus, StatusLimits
from coop_qp.studies.sweep import Strategy, resolve_strategies


@dataclass(frozen=True)
class CompareResult:
    """The runs of a comparison.

    Attributes:
        task: the task's name.
        strategies: what ran, in order.
        rows: per strategy the metrics of ``coop-qp run --json`` (``strategy`` added); a
            strategy that could not be built has status ``invalid`` and the error.
        results: the full results (metrics, log) of the strategies that ran, by name.
    """

    task: str
    strategies: list[Strategy]
    rows: list[dict[str, Any]]
    results: dict[str, RunResult]

    def to_dicts(self) -> list[dict[str, Any]]:
        """The rows, as ``--json`` writes them."""
        return list(self.rows)

    def to_frame(self) -> Any:
        """The rows as a pandas DataFrame, one per strategy (nested metrics flattened)."""
        from coop_qp.studies.workers import import_pandas

        return import_pandas().json_normalize(self.rows)

    @property
    def all_ok(self) -> bool:
        return all(r["status"] == RunStatus.OK.value for r in self.rows)

    def __repr__(self) -> str:
        """The task and each strategy's status (the table is :meth:`table`)."""
        from coop_qp.display import shorten

        runs = ", ".join(f"{r['strategy']} {r['status']}" for r in self.rows)
        return shorten(
            f"CompareResult(task={self.task!r}, {len(self.rows)} strategies: {runs})", 400
        )

    def _repr_html_(self) -> str:
        """The comparison table, one row per strategy."""
        from coop_qp.display import metrics_rows_html

        return metrics_rows_html(self.rows, f"{self.task}: {len(self.rows)} strategies")

    def table(self) -> str:
        """The comparison table for the terminal."""
        header = (
            f"{'strategy':<22} {'controller':<17} {'status':<17} {'pos max mm':>10} "
            f"{'rot max rad':>11} {'f_int N':>8} {'peak tau':>9} {'sat':>5} {'tick us':>8}"
        )
        lines = [header, "-" * len(header)]
        for r in self.rows:
            if r["status"] == RunStatus.INVALID.value:
                lines.append(
                    f"{r['strategy']:<22} {r['controller']:<17} invalid: {r['status_detail']}"
                )
                continue
            lines.append(
                f"{r['strategy']:<22} {r['controller']:<17} {r['status']:<17} "
                f"{r['position_error_max_m'] * 1e3:10.3f} {r['orientation_error_max_rad']:11.5f} "
                f"{r['internal_force_rms_N']:8.2f} {r['peak_torque_ratio']:9.3f} "
                f"{r['saturated_ticks']:5d} {r['tick_time_median_us']:8.0f}"
                + ("*" if record_compiled(r) is False else "")
            )
        note = path_footnote(self.rows)
        return "\n".join(lines if note is None else [*lines, note])


def compare(
    task: str | Path | Scenario = DEFAULT_TASK,
    controllers: Sequence[str] | None = None,
    allocators: Sequence[str] | None = None,
    duration: float | None = None,
    limits: StatusLimits | None = None,
    progress: bool = False,
    on_run: Callable[[int, int, Strategy, dict[str, Any]], None] | None = None,
    seed: int | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> CompareResult:
    """Run the task once per strategy.

    Args:
        task: a task name, path or Scenario.
        controllers: controller types (default: the task's).
        allocators: allocators for the allocating controllers (default: every registered one).
        duration: override of the task's duration [s].
        limits: status thresholds (default: the task's).
        progress: a progress bar per run.
        on_run: called after each run with (index from 1, count, strategy, row).
        seed: the seed of the task's ``[perturbations]`` (None: the task's): every strategy
            sees the same draws (belief, link masses, noise streams, pushes).
        overrides: task fields set over the file's, by dotted path (see
            :func:`coop_qp.run`).

    Raises:
        ScenarioError: the task (with the overrides) is invalid.
        UnknownNameError: a name is unknown (checked for every name before any run).
        OptionError: ``duration`` is not a positive number of steps, or ``seed`` is not a
            non-negative integer.
        SweepSpecError: allocators were given but no controller allocates.
    """
    scenario = resolve_task(task, overrides)
    check_overrides(scenario, duration=duration)
    scenario = with_seed(scenario, seed)
    strategies = resolve_strategies(scenario, controllers, allocators)
    rows: list[dict[str, Any]] = []
    results: dict[str, RunResult] = {}
    for k, s in enumerate(strategies, start=1):
        try:
            result = run(
                scenario,
                controller=s.controller,
                allocator=s.allocator,
                duration=duration,
                limits=limits,
                progress=progress,
            )
        except CoopQPError as exc:
            row: dict[str, Any] = {
                "strategy": s.name,
                "task": scenario.name,
                "controller": s.controller,
                "allocator": s.allocator or "",
                "status": RunStatus.INVALID.value,
                "status_detail": str(exc),
            }
        else:
            results[s.name] = result
            row = {"strategy": s.name, **result.metrics.to_dict()}
            if result.log.perturbations:
                row["perturbations"] = result.log.perturbations
        rows.append(row)
        if on_run is not None:
            on_run(k, len(strategies), s, row)
    return CompareResult(scenario.name, strategies, rows, results)
