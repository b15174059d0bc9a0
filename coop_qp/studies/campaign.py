"""Campaigns: many trials of every strategy on one task, each trial a draw of the real world.

A task's ``[perturbations]`` table (model error, noise, latency, pushes) makes a run one draw
of the world; a campaign runs ``trials`` draws per strategy and says how sure the comparison
is. Trial ``k`` (from 0) of every strategy uses the seed ``base_seed + k``, ``base_seed``
being ``seed`` or else the task's ``[perturbations] seed``: every strategy meets the same
worlds (paired trials: the same believed object, link masses, noise streams and pushes, as
each run's ``perturbations`` record shows). Consecutive seeds are enough because each run
spreads its seed over its random sources with NumPy's ``SeedSequence`` (docs/perturbations.md);
two campaigns with base seeds 0 and 100 share their trials from seed 100 on, and reuse them
from the store.

The runs go through the store and workers of ``sweep`` and ``stress``
(:class:`~coop_qp.studies.store.RunStore`, :class:`~coop_qp.studies.workers.Dispatcher`): each
finished run is appended at once under a key of the task content (its perturbation table
included), the strategy, the seed and the run settings, so a killed campaign loses only the
runs in flight and the same command resumes. The statistics (:mod:`.statistics`) are computed
from the records alone, so a store can be recounted independently.
"""

from __future__ import annotations

import dataclasses
import itertools
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from coop_qp.arguments import path_arg
from coop_qp.bounds import MAX_TRIALS, MAX_VALUES, check_count
from coop_qp.exceptions import OptionError
from coop_qp.metrics import path_footnote
from coop_qp.scenario.task_file import parse_scenario
from coop_qp.status import RunStatus, StatusLimits
from coop_qp.studies.statistics import (
    Interval,
    Spread,
    mcnemar_exact,
    median,
    paired_differences,
    summarize,
    wilson_interval,
)
from coop_qp.studies.store import RunStore
from coop_qp.studies.sweep import (
    RunSpec,
    Strategy,
    _bar,
    execute,
    load_task_data,
    resolve_strategies,
)
from coop_qp.studies.workers import Dispatcher, open_executor

# (record key, column name, title with unit, scale for the table) of the metrics summarized;
# every one is "smaller is better". Slip is reported only for strategies whose runs have pads.
METRICS: tuple[tuple[str, str, str, float], ...] = (
    ("peak_torque_ratio", "peak_torque_ratio", "peak |tau|/lim", 1.0),
    ("position_error_max_m", "position_error_max_mm", "pos max mm", 1e3),
    ("orientation_error_max_rad", "orientation_error_max_mrad", "rot max mrad", 1e3),
    ("internal_force_rms_N", "internal_force_rms_N", "f_int rms N", 1.0),
    ("slip_max_m", "slip_max_mm", "slip max mm", 1e3),
)
PAIRED_METRIC = "peak_torque_ratio"  # of the median paired difference


@dataclass(frozen=True)
class StrategySummary:
    """One strategy over the campaign's trials.

    Attributes:
        strategy: its name (as in ``compare``).
        trials: trials run.
        successes: trials with status ``ok``.
        interval: the Wilson interval of the success rate.
        status_counts: trials per status (only statuses that occurred).
        metrics: per metric of :data:`METRICS` (record key) its spread over the trials that
            have it (slip only where pads are used), in the record's units.
    """

    strategy: str
    trials: int
    successes: int
    interval: Interval
    status_counts: dict[str, int]
    metrics: dict[str, Spread]

    @property
    def success_rate(self) -> float:
        """Successes over trials [-] (NaN with no trial)."""
        return self.successes / self.trials if self.trials else float("nan")

    def to_dict(self) -> dict[str, Any]:
        """A flat row: counts, rate and interval, then ``METRIC_median/_p90/_worst``."""
        row: dict[str, Any] = {
            "strategy": self.strategy,
            "trials": self.trials,
            "successes": self.successes,
            "success_rate": self.success_rate,
            "success_low": self.interval.low,
            "success_high": self.interval.high,
        }
        for status in RunStatus:
            row[f"n_{status.value}"] = self.status_counts.get(status.value, 0)
        for key, spread in self.metrics.items():
            row[f"{key}_median"] = spread.median
            row[f"{key}_p90"] = spread.p90
            row[f"{key}_worst"] = spread.worst
        return row


@dataclass(frozen=True)
class PairComparison:
    """Two strategies on the same seeds.

    Attributes:
        a, b: the strategies' names.
        both: trials both succeeded in.
        only_a: trials only ``a`` succeeded in (``a`` won alone).
        only_b: trials only ``b`` succeeded in.
        neither: trials both failed.
        p_value: exact McNemar test of ``only_a`` against ``only_b`` (two-sided).
        peak_torque_ratio_difference: the median over trials of ``a``'s peak torque ratio
            minus ``b``'s [-] (negative: ``a`` keeps more torque margin); None when no trial
            has both.
        pairs: trials with both peak torque ratios.
    """

    a: str
    b: str
    both: int
    only_a: int
    only_b: int
    neither: int
    p_value: float
    peak_torque_ratio_difference: float | None
    pairs: int

    def to_dict(self) -> dict[str, Any]:
        return {
            "a": self.a,
            "b": self.b,
            "both_ok": self.both,
            "only_a_ok": self.only_a,
            "only_b_ok": self.only_b,
            "neither_ok": self.neither,
            "mcnemar_p": self.p_value,
            "peak_torque_ratio_median_difference": self.peak_torque_ratio_difference,
            "paired_trials": self.pairs,
        }


def summarize_strategy(name: str, records: Sequence[dict[str, Any]]) -> StrategySummary:
    """The summary of one strategy's trial records (store records, in trial order)."""
    counts: dict[str, int] = {}
    for r in records:
        counts[str(r.get("status"))] = counts.get(str(r.get("status")), 0) + 1
    successes = counts.get(RunStatus.OK.value, 0)
    metrics: dict[str, Spread] = {}
    for key, *_ in METRICS:
        values = [_value(r, key) for r in records]
        if key == "slip_max_m" and all(v is None for v in values):
            continue  # no pads
        metrics[key] = summarize(values)
    return StrategySummary(
        name, len(records), successes, wilson_interval(successes, len(records)), counts, metrics
    )


def compare_pair(
    a: str, b: str, records_a: Sequence[dict[str, Any]], records_b: Sequence[dict[str, Any]]
) -> PairComparison:
    """Paired comparison of two strategies' records, trial ``k`` against trial ``k``."""
    ok_a = [r.get("status") == RunStatus.OK.value for r in records_a]
    ok_b = [r.get("status") == RunStatus.OK.value for r in records_b]
    if len(ok_a) != len(ok_b):
        raise ValueError(f"paired strategies need as many trials: {len(ok_a)} and {len(ok_b)}.")
    both = sum(x and y for x, y in zip(ok_a, ok_b, strict=True))
    only_a = sum(x and not y for x, y in zip(ok_a, ok_b, strict=True))
    only_b = sum(y and not x for x, y in zip(ok_a, ok_b, strict=True))
    d = paired_differences(
        [_value(r, PAIRED_METRIC) for r in records_a],
        [_value(r, PAIRED_METRIC) for r in records_b],
    )
    return PairComparison(
        a,
        b,
        both,
        only_a,
        only_b,
        len(ok_a) - both - only_a - only_b,
        mcnemar_exact(only_a, only_b),
        median(d),
        int(d.size),
    )


def _value(record: dict[str, Any], key: str) -> float | None:
    v = record.get(key)
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else None


@dataclass(frozen=True)
class CampaignTiming:
    """What a campaign's new runs cost, measured (the runs served from the store cost none).

    Attributes:
        wall_s: from the first submission to the last record stored [s].
        capacity: runs executed at once (worker processes, or the cluster's threads).
        runs: runs executed now.
        run_s: their time inside the workers, summed [s] (each run's ``timing.run_s``).
        loop_s: their closed loops, summed [s] (``timing.loop_s``): the simulation proper.
        workers: distinct worker processes that ran them (by process id).
    """

    wall_s: float
    capacity: int
    runs: int
    run_s: float
    loop_s: float
    workers: int

    @classmethod
    def of(cls, records: Sequence[dict[str, Any]], wall_s: float, capacity: int) -> CampaignTiming:
        """The timing of the new runs' ``records`` (those with a ``timing``)."""
        timed = [r["timing"] for r in records if isinstance(r.get("timing"), dict)]
        return cls(
            wall_s,
            capacity,
            len(timed),
            float(sum(t.get("run_s", 0.0) for t in timed)),
            float(sum(t.get("loop_s", 0.0) for t in timed)),
            len({t.get("pid") for t in timed}),
        )

    @property
    def runs_per_minute(self) -> float:
        """New runs per minute of wall time [1/min] (NaN with none)."""
        return 60.0 * self.runs / self.wall_s if self.runs and self.wall_s > 0 else float("nan")

    @property
    def simulating_fraction(self) -> float:
        """The closed loops' time over the workers' time (``capacity`` x wall) [-]: what
        the workers spent simulating; the rest is each run's fixed cost (task, assembly,
        scene, metrics), the transfer of runs and records, the store and idle workers."""
        total = self.capacity * self.wall_s
        return self.loop_s / total if self.runs and total > 0 else float("nan")

    @property
    def in_run_fraction(self) -> float:
        """The closed loops' time over the runs' own time inside the workers [-] (without
        the transfers, the store and idle workers)."""
        return self.loop_s / self.run_s if self.run_s > 0 else float("nan")

    def to_dict(self) -> dict[str, Any]:
        return {
            **dataclasses.asdict(self),
            "runs_per_minute": self.runs_per_minute,
            "simulating_fraction": self.simulating_fraction,
            "in_run_fraction": self.in_run_fraction,
        }

    def summary(self) -> str:
        """One line for the terminal."""
        return (
            f"{self.runs} new runs in {self.wall_s:.1f} s on {self.capacity} worker(s) "
            f"({self.workers} process(es)): {self.runs_per_minute:.0f} runs/min, "
            f"{100 * self.simulating_fraction:.0f} % of the workers' time simulating "
            f"({100 * self.in_run_fraction:.0f} % of the runs' own time)"
        )


@dataclass(frozen=True)
class CampaignResult:
    """The trials of a campaign and their statistics.

    Attributes:
        task: the task's name.
        trials: trials per strategy.
        base_seed: trial ``k`` used the seed ``base_seed + k``.
        strategies: what ran, in order.
        records: per strategy name, its store records in trial order.
        summaries: per strategy, in order.
        pairs: every two strategies (in the order of ``strategies``).
        new: runs executed now.
        cached: runs served from the store.
        specs: per strategy name, what each trial ran (plain data: a trial can be run again
            to get its full log, as the report page does for the worst trials).
        timing: what the new runs cost (None: not measured, e.g. a result rebuilt from
            records).
    """

    task: str
    trials: int
    base_seed: int
    strategies: list[Strategy]
    records: dict[str, list[dict[str, Any]]]
    summaries: list[StrategySummary]
    pairs: list[PairComparison]
    new: int = 0
    cached: int = 0
    specs: dict[str, list[RunSpec]] = dataclasses.field(default_factory=dict, repr=False)
    timing: CampaignTiming | None = dataclasses.field(default=None, repr=False, compare=False)

    @property
    def seeds(self) -> list[int]:
        """The seed of each trial."""
        return [self.base_seed + k for k in range(self.trials)]

    def to_dict(self) -> dict[str, Any]:
        """What ``--json`` writes: the settings, the strategy rows and the pairs (not the
        timing, which depends on the machine and on what the store already held)."""
        return {
            "task": self.task,
            "trials": self.trials,
            "base_seed": self.base_seed,
            "seeds": f"base_seed + k, k = 0..{self.trials - 1}",
            "confidence": self.summaries[0].interval.confidence if self.summaries else None,
            "strategies": [s.to_dict() for s in self.summaries],
            "pairs": [p.to_dict() for p in self.pairs],
        }

    def to_frame(self) -> Any:
        """One row per strategy (the columns of :meth:`StrategySummary.to_dict`)."""
        from coop_qp.studies.workers import import_pandas

        return import_pandas().DataFrame([s.to_dict() for s in self.summaries])

    def pairs_frame(self) -> Any:
        """One row per pair of strategies (the columns of :meth:`PairComparison.to_dict`)."""
        from coop_qp.studies.workers import import_pandas

        return import_pandas().DataFrame([p.to_dict() for p in self.pairs])

    def runs_frame(self) -> Any:
        """Every trial's record, one row per run (nested fields flattened)."""
        from coop_qp.studies.workers import import_pandas

        rows = [r for s in self.strategies for r in self.records[s.name]]
        return import_pandas().json_normalize(rows)

    def __repr__(self) -> str:
        """The task, the trials and each strategy's success rate with its interval."""
        from coop_qp.display import shorten

        rates = ", ".join(
            f"{s.strategy} {s.successes}/{s.trials} ok "
            f"[{100 * s.interval.low:.0f}-{100 * s.interval.high:.0f} %]"
            for s in self.summaries
        )
        return shorten(
            f"CampaignResult(task={self.task!r}, {self.trials} trials from seed "
            f"{self.base_seed}: {rates})",
            400,
        )

    def _repr_html_(self) -> str:
        """The strategy table and the paired comparison."""
        from coop_qp.display import html_table

        caption = (
            f"{self.task}: {self.trials} trials per strategy (seeds {self.base_seed} to "
            f"{self.base_seed + self.trials - 1})"
        )
        heads, rows = self._strategy_rows()
        pheads, prows = self._pair_rows()
        return html_table(heads, rows, caption + "; metrics: median / p90 / worst") + html_table(
            pheads, prows, "paired trials"
        )

    def _strategy_rows(self) -> tuple[list[str], list[list[str]]]:
        heads = ["strategy", "ok", "success [95 % CI]", "statuses"]
        shown = [m for m in METRICS if any(m[0] in s.metrics for s in self.summaries)]
        heads += [title for _, _, title, _ in shown]
        rows = []
        for s in self.summaries:
            statuses = ", ".join(f"{k} {n}" for k, n in s.status_counts.items())
            row = [
                s.strategy,
                f"{s.successes}/{s.trials}",
                f"{100 * s.success_rate:.0f} % [{100 * s.interval.low:.0f}, "
                f"{100 * s.interval.high:.0f}]",
                statuses,
            ]
            for key, _, _, scale in shown:
                spread = s.metrics.get(key)
                row.append(_spread_text(spread, scale))
            rows.append(row)
        return heads, rows

    def _pair_rows(self) -> tuple[list[str], list[list[str]]]:
        heads = ["a", "b", "only a ok", "only b ok", "both", "neither", "McNemar p"]
        heads.append("median peak |tau|/limit a - b")
        rows = [
            [
                p.a,
                p.b,
                str(p.only_a),
                str(p.only_b),
                str(p.both),
                str(p.neither),
                f"{p.p_value:.3g}",
                "-"
                if p.peak_torque_ratio_difference is None
                else f"{p.peak_torque_ratio_difference:+.4f}",
            ]
            for p in self.pairs
        ]
        return heads, rows

    def table(self) -> str:
        """The strategy table and the paired comparison, for the terminal."""
        out = [
            f"{self.task}: {self.trials} paired trials per strategy, seeds {self.base_seed} "
            f"to {self.base_seed + self.trials - 1}; success: Wilson 95 % interval; metrics: "
            "median / p90 / worst over the trials",
            "",
        ]
        tables = [self._strategy_rows()]
        if self.pairs:  # one strategy: no pair to compare
            tables.append(self._pair_rows())
        for heads, rows in tables:
            widths = [max([len(h), *(len(r[i]) for r in rows)]) for i, h in enumerate(heads)]
            line = "  ".join(h.ljust(w) for h, w in zip(heads, widths, strict=True)).rstrip()
            out += [line, "-" * len(line)]
            out += [
                "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in rows
            ]
            out.append("")
        if self.pairs:
            out.append(
                "paired: trials only a / only b kept ok on the same seed, exact McNemar "
                "p-value, median of a's peak torque ratio minus b's"
            )
        note = path_footnote([r for s in self.strategies for r in self.records[s.name]], "")
        if note is not None:
            out.append(note)
        return "\n".join(out)


def _spread_text(spread: Spread | None, scale: float) -> str:
    if spread is None or spread.median is None:
        return "-"
    parts = (spread.median, spread.p90, spread.worst)
    return " / ".join(f"{v * scale:.3g}" for v in parts if v is not None)


def from_records(
    task: str,
    strategies: Sequence[Strategy],
    records: dict[str, list[dict[str, Any]]],
    base_seed: int,
    new: int = 0,
    cached: int = 0,
    specs: dict[str, list[RunSpec]] | None = None,
    timing: CampaignTiming | None = None,
) -> CampaignResult:
    """The result of a campaign from its records (per strategy, in trial order)."""
    trials = len(records[strategies[0].name]) if strategies else 0
    summaries = [summarize_strategy(s.name, records[s.name]) for s in strategies]
    pairs = [
        compare_pair(a.name, b.name, records[a.name], records[b.name])
        for a, b in itertools.combinations(strategies, 2)
    ]
    return CampaignResult(
        task,
        trials,
        base_seed,
        list(strategies),
        records,
        summaries,
        pairs,
        new,
        cached,
        dict(specs or {}),
        timing,
    )


def check_trials(trials: object, strategies: int = 1, what: str = "trials") -> int:
    """``trials`` as a count from 1 to :data:`MAX_TRIALS`, with at most :data:`MAX_VALUES`
    runs in all.

    Raises:
        OptionError: not a whole number, out of range, or too many runs in all.
    """
    n = check_count(what, trials, 1, MAX_TRIALS)
    if n * strategies > MAX_VALUES:
        raise OptionError(
            what,
            f"{n} trials of {strategies} strategies are {n * strategies} runs, more than the "
            f"{MAX_VALUES} of one campaign; give fewer trials or strategies.",
        )
    return n


def campaign(
    task: str | Path,
    trials: int,
    store: str | Path,
    seed: int | None = None,
    controllers: Sequence[str] | None = None,
    allocators: Sequence[str] | None = None,
    duration: float | None = None,
    limits: StatusLimits | None = None,
    workers: int | None = 1,
    cluster: str | None = None,
    progress: bool = True,
    run_fn: Callable[[RunSpec], dict[str, Any]] = execute,
    overrides: Mapping[str, Any] | None = None,
) -> CampaignResult:
    """Run ``trials`` paired trials of every strategy, each run in ``store``; the statistics.

    Args:
        task: a task name or path; its ``[perturbations]`` table is what a trial draws.
        trials: trials per strategy (1 to :data:`~coop_qp.bounds.MAX_TRIALS`).
        store: the JSON-lines store (created; rerun the same campaign to resume).
        seed: the base seed: trial ``k`` uses ``seed + k`` (None: the task's seed).
        controllers: controller types (default: the task's).
        allocators: allocators of the allocating controllers (default: every registered one).
        duration: override of the task's duration [s].
        limits: thresholds of the status (default: the task's).
        workers: worker processes (1: in this process; None: every core).
        cluster: a Dask scheduler address to send the runs to instead.
        progress: show a progress bar.
        run_fn: what runs a trial (in this process only; for tests).
        overrides: task fields set over the file's before the campaign, by dotted path (see
            :func:`coop_qp.run`); ``{"perturbations.latency_ticks": 2}`` changes the world.

    Raises:
        OptionError: ``trials``, ``seed``, ``duration`` or ``workers`` out of range.
        UnknownNameError: a strategy name is unknown (checked before any run).
        ScenarioError: the task file is wrong.
        StoreError: ``store`` is not a store of coop_qp.
    """
    store = path_arg(store, "store")
    path, data = load_task_data(task, overrides)
    scenario = parse_scenario(data, path, overrides)
    from coop_qp.api import check_overrides, with_seed

    check_overrides(scenario, duration=duration)
    base = with_seed(scenario, seed).perturbations.seed
    strategies = resolve_strategies(scenario, controllers, allocators)
    trials = check_trials(trials, len(strategies))
    if base + trials - 1 >= 2**63:
        raise OptionError("seed", f"seed + trials must stay below 2^63, got {base} + {trials}.")
    specs = [
        (
            s,
            RunSpec(
                data,
                str(path),
                "",
                0.0,
                s.controller,
                s.allocator,
                duration,
                limits,
                s.name,
                base + k,
                tuple((overrides or {}).items()),
            ),
        )
        for k in range(trials)
        for s in strategies
    ]
    bar = _bar(len(specs), f"campaign {scenario.name}") if progress else None
    found: dict[str, dict[str, Any]] = {}
    fresh: list[dict[str, Any]] = []
    try:
        with open_executor(workers, cluster) as (executor, capacity):
            dispatcher = Dispatcher(RunStore(store), executor, run_fn, bar)
            started = time.perf_counter()
            for _, spec in specs:
                dispatcher.submit(spec)
            while batch := dispatcher.next_done():
                for spec, record in batch:
                    found[spec.key] = record
            wall = time.perf_counter() - started
            fresh = dispatcher.fresh
    finally:
        if bar is not None:
            bar.close()
    records: dict[str, list[dict[str, Any]]] = {s.name: [] for s in strategies}
    trial_specs: dict[str, list[RunSpec]] = {s.name: [] for s in strategies}
    for s, spec in specs:
        records[s.name].append(found[spec.key])
        trial_specs[s.name].append(spec)
    return from_records(
        scenario.name,
        strategies,
        records,
        base,
        dispatcher.new,
        dispatcher.cached,
        trial_specs,
        CampaignTiming.of(fresh, wall, capacity),
    )
