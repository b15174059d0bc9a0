"""What a run's status means: the criteria, their thresholds and their order.

A run is ``ok`` only when every criterion holds. The thresholds come from the task's
``[limits]`` table (``docs/tasks.md``) or the command line (``--max-position-error`` ...);
the defaults are 1 cm and 0.05 rad of object error and no commanded torque beyond a joint's
limit. When several criteria fail, the status is the first of :data:`SEVERITY` that failed
(a divergence explains everything after it; a saturation usually explains the tracking
error that follows it, since MuJoCo clamps the torque that the controller asked for), and
``violations`` lists them all.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from coop_qp.params import param


class RunStatus(enum.StrEnum):
    """The outcome of one run; ``coop-qp run`` exits 0 only for :attr:`OK`."""

    OK = "ok"
    SATURATED = "saturated"  # commanded |tau| beyond the limit on some tick
    TRACKING_LOST = "tracking_lost"  # object error beyond the threshold
    DIVERGED = "diverged"  # non-finite state, runaway joint speed or torn weld
    GRASP_LOST = "grasp_lost"  # a friction pad slid beyond its threshold, slides, or fell
    CONTROLLER_FAILED = "controller_failed"  # exception, non-finite torques, failed QP ticks
    BOUND_EXCEEDED = "bound_exceeded"  # a configured internal-wrench bound broken as measured
    INVALID = "invalid"  # the task could not be built (sweep point: unreachable grasp, ...)


SEVERITY: tuple[RunStatus, ...] = (
    RunStatus.INVALID,
    RunStatus.DIVERGED,
    RunStatus.GRASP_LOST,
    RunStatus.CONTROLLER_FAILED,
    RunStatus.SATURATED,
    RunStatus.BOUND_EXCEEDED,
    RunStatus.TRACKING_LOST,
)

STATUS_MEANING: dict[RunStatus, str] = {
    RunStatus.INVALID: "the point of a sweep could not be built (a bad value, an unreachable "
    "grasp)",
    RunStatus.DIVERGED: "non-finite state, a joint faster than 50 rad/s, or a weld torn by "
    "more than 2 cm",
    RunStatus.GRASP_LOST: "a friction pad slid more than 5 mm / 0.05 rad on the object, or "
    "slides on its friction limit (a slip rate over 0.5 s), or the object fell",
    RunStatus.CONTROLLER_FAILED: "the controller raised, returned non-finite torques, or had "
    "more failed QP ticks than failed_ticks_max",
    RunStatus.SATURATED: "more than saturated_ticks_max ticks with a commanded torque beyond "
    "torque_ratio_max x its limit",
    RunStatus.BOUND_EXCEEDED: "a configured internal-wrench bound (qp, qp_minimax) exceeded "
    "as measured by more than internal_bound_tolerance (1 %)",
    RunStatus.TRACKING_LOST: "the object's error exceeded position_error_max / "
    "orientation_error_max",
    RunStatus.OK: "none of the above",
}
"""What each status means, in :data:`SEVERITY` order (``--help`` and ``docs/tasks.md``)."""


def status_help() -> str:
    """The run statuses and their meaning, most severe first, for ``--help``."""
    order = (*SEVERITY, RunStatus.OK)
    width = max(len(s.value) for s in order)
    lines = ["run status (the first that applies; 'coop-qp run' exits 0 only for ok):"]
    lines += [f"  {s.value:<{width}}  {STATUS_MEANING[s]}" for s in order]
    return "\n".join(lines)


@dataclass(frozen=True)
class StatusLimits:
    """Thresholds of the run status (``[limits]`` in a task file).

    Attributes:
        position_error_max: object position error beyond which tracking is lost [m].
        orientation_error_max: object orientation error beyond which tracking is lost [rad].
        torque_ratio_max: a tick is saturated when some ``|tau_j| / tau_limit_j`` exceeds it.
        saturated_ticks_max: how many saturated ticks a run may have and stay ``ok``.
        failed_ticks_max: how many failed QP solves a run may have and stay ``ok``.
        internal_bound_tolerance: a configured internal force (moment) bound exceeded as
            measured by more than this fraction of it is a violation [-].
    """

    position_error_max: float = param(
        0.01, unit="m", positive=True, help="object position error that loses tracking"
    )
    orientation_error_max: float = param(
        0.05, unit="rad", positive=True, help="object orientation error that loses tracking"
    )
    torque_ratio_max: float = param(
        1.0, positive=True, help="|tau|/limit beyond which a tick is saturated"
    )
    saturated_ticks_max: int = param(0, nonnegative=True, help="saturated ticks allowed")
    failed_ticks_max: int = param(0, nonnegative=True, help="failed QP ticks allowed")
    internal_bound_tolerance: float = param(
        0.01,
        nonnegative=True,
        help="relative excess of a configured internal-wrench bound, as measured, that "
        "makes a run bound_exceeded",
    )

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ValueError(
                    f"limit {f.name} must be a finite number >= 0, got {value!r}; fix it in "
                    f"[limits] or on the command line."
                )

    def replace(self, **changes: Any) -> StatusLimits:
        """A copy with the given thresholds changed (``None`` values are ignored)."""
        return dataclasses.replace(self, **{k: v for k, v in changes.items() if v is not None})

    def to_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class Verdict:
    """The status of a run, why, and every criterion that failed."""

    status: RunStatus
    detail: str
    violations: tuple[RunStatus, ...]


def judge(
    log_status: str,
    position_error_max_m: float,
    orientation_error_max_rad: float,
    saturated_ticks: int,
    peak_torque_ratio: float,
    report: Mapping[str, Any],
    limits: StatusLimits,
) -> Verdict:
    """Classify one run.

    Args:
        log_status: what the runner recorded ("ok", "diverged at ...", "grasp_lost at ...",
            "controller failed ...").
        position_error_max_m: largest object position error [m].
        orientation_error_max_rad: largest object orientation error [rad].
        saturated_ticks: ticks where some ``|tau|/limit`` exceeded ``limits.torque_ratio_max``.
        peak_torque_ratio: largest ``|tau|/limit`` of the run [-].
        report: the controller report (``qp_failed_ticks``, and the internal-wrench bounds
            against their measured peaks, ``internal_force_bound_N`` and
            ``internal_force_peak_N``, ``internal_moment_bound_Nm`` and
            ``internal_moment_peak_Nm``, are read from it).
        limits: the thresholds.
    """
    found: dict[RunStatus, str] = {}
    if log_status.startswith("diverged"):
        found[RunStatus.DIVERGED] = log_status
    elif log_status.startswith("grasp_lost"):
        found[RunStatus.GRASP_LOST] = log_status
    elif log_status.startswith("controller"):
        found[RunStatus.CONTROLLER_FAILED] = log_status
    failed = int(report.get("qp_failed_ticks", 0))
    if failed > limits.failed_ticks_max and RunStatus.CONTROLLER_FAILED not in found:
        found[RunStatus.CONTROLLER_FAILED] = f"{failed} failed QP ticks"
    exceeded = _bounds_exceeded(report, limits.internal_bound_tolerance)
    if exceeded:
        found[RunStatus.BOUND_EXCEEDED] = exceeded
    if saturated_ticks > limits.saturated_ticks_max:
        found[RunStatus.SATURATED] = (
            f"{saturated_ticks} ticks beyond {limits.torque_ratio_max:g} x the torque limit "
            f"(peak {peak_torque_ratio:.3f})"
        )
    lost = []
    if not position_error_max_m <= limits.position_error_max:
        lost.append(
            f"position error {position_error_max_m * 1e3:.1f} mm > "
            f"{limits.position_error_max * 1e3:g} mm"
        )
    if not orientation_error_max_rad <= limits.orientation_error_max:
        lost.append(
            f"orientation error {orientation_error_max_rad:.3f} rad > "
            f"{limits.orientation_error_max:g} rad"
        )
    if lost:
        found[RunStatus.TRACKING_LOST] = ", ".join(lost)
    violations = tuple(s for s in SEVERITY if s in found)
    if not violations:
        return Verdict(RunStatus.OK, "", ())
    return Verdict(violations[0], "; ".join(found[s] for s in violations), violations)


def _bounds_exceeded(report: Mapping[str, Any], tolerance: float) -> str:
    """Which configured internal-wrench bounds the measured peaks exceed by more than
    ``tolerance`` of them ("" if none)."""
    out = []
    for what, unit, bound_key, peak_key in (
        ("force", "N", "internal_force_bound_N", "internal_force_peak_N"),
        ("moment", "N m", "internal_moment_bound_Nm", "internal_moment_peak_Nm"),
    ):
        bound, peak = report.get(bound_key), report.get(peak_key)
        if bound is None or peak is None:
            continue
        if not peak <= bound * (1.0 + tolerance):
            out.append(
                f"internal {what} {peak:.3f} {unit} as measured > its bound {bound:g} {unit} "
                f"(+{tolerance:.0%})"
            )
    if out and "internal_bound_exceeded_ticks" in report:
        out[-1] += f", {int(report['internal_bound_exceeded_ticks'])} ticks over"
    return "; ".join(out)
