"""Figures of merit of a run, computed from its :class:`~coop_qp.simulation.log.RunLog`.

Tracking errors compare the object frame measured in MuJoCo (free body) with the desired
one. Internal wrenches are the null-space part of the weld wrenches measured in MuJoCo
(non-squeezing decomposition, :mod:`coop_qp.models.grasp`); per tick their size is the RMS over
grasps of |f| (resp. |m|), then RMS over time; their peaks (``internal_force_max_N``,
``internal_torque_max_Nm``) are the largest component of any grasp's internal force
(moment) over the run, what the QP's per-axis bounds bound. Torque ratios use the commanded torques
(before MuJoCo clamps them at the actuator limits). A joint-limit tick is one where some
joint is more than :data:`JOINT_LIMIT_TOLERANCE` past its position limit (MuJoCo's limits
are stiff constraints, so only a run that fights them gets there).

Friction grasps (:func:`contact_metrics`, from the runner's ``contact_*`` series): per pad the
largest slip on the object (translation [m], rotation [rad]), the smallest margin to the
friction cone the controllers use (1: pure push, 0: on the boundary, < 0: outside), the
smallest margin to MuJoCo's own elliptic cone of radius ``mu`` per contact point
(``friction_margin_true_min``; 0: a point on its limit, the only place it can slide) and the
ticks with the contact lost (normal force below :data:`CONTACT_LOST_FORCE`); the worst pad
at the top level of ``--json``, every pad under ``contacts``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from coop_qp.kernels import JIT, NOT_COMPILED
from coop_qp.simulation.log import PATH_NOT_RECORDED, RunLog
from coop_qp.status import StatusLimits, judge
from coop_qp.text import safe_text

WINDOW = 2.0  # [s] for the first/last error windows
JOINT_LIMIT_TOLERANCE = 1e-3  # [rad or m] past a position limit counts as a violation
CONTACT_LOST_FORCE = 0.1  # [N] a pad pressing less than this has lost its contact


@dataclass(frozen=True)
class ArmMetrics:
    peak_torque_ratio: float
    rms_torque_ratio: float
    peak_joint: str  # "j<k>" index of the joint with the peak ratio


@dataclass(frozen=True)
class Metrics:
    """The metrics of one run (``--json`` writes :meth:`to_dict`)."""

    task: str
    controller: str
    allocator: str
    status: str  # a RunStatus value: ok, saturated, tracking_lost, diverged, ...
    ticks: int
    duration_s: float
    position_error_rms_m: float
    position_error_max_m: float
    orientation_error_rms_rad: float
    orientation_error_max_rad: float
    position_error_rms_first_m: float
    position_error_rms_last_m: float
    internal_force_rms_N: float
    internal_torque_rms_Nm: float
    peak_torque_ratio: float
    saturated_ticks: int
    tick_time_median_us: float
    tick_time_p99_us: float
    arms: dict[str, ArmMetrics]
    status_detail: str = ""  # why the status is not ok (every failed criterion)
    violations: tuple[str, ...] = ()  # every failed criterion, most severe first
    extra: dict[str, Any] = field(default_factory=dict)
    joint_limit_ticks: int = 0  # ticks with a joint past its position limit
    joint_limit_excess_max: float = 0.0  # [rad or m] the largest excess past a limit
    # [N], [N m] the largest internal force (moment) component of any grasp over the run, the
    # quantity the QP's per-axis internal bounds bound (world axes, non-squeezing split)
    internal_force_max_N: float = math.nan
    internal_torque_max_Nm: float = math.nan
    # Which code computed the ticks: the controller's compiled path (None: none), why not,
    # and the ticks its readable reference code computed (see :func:`path_notice`).
    fast_path: str | None = None
    fast_path_refusal: str | None = None
    reference_ticks: int = 0

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        extra = d.pop("extra")
        d.update(extra)
        return d


def tracking_errors(log: RunLog) -> tuple[np.ndarray, np.ndarray]:
    """Per tick position error [m] and orientation error [rad] of the object frame."""
    pos = np.linalg.norm(log.desired_pose[:, :3, 3] - log.object_pose[:, :3, 3], axis=1)
    rot = np.array(
        [
            np.linalg.norm(pin.log3(d[:3, :3] @ m[:3, :3].T))
            for d, m in zip(log.desired_pose, log.object_pose, strict=True)
        ]
    )
    return pos, rot


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else float("nan")


def _max(x: np.ndarray) -> float:
    return float(np.max(x)) if x.size else float("nan")


def contact_metrics(log: RunLog) -> dict[str, Any]:
    """Slip, cone margin and lost contact of the pads (module docstring); empty without pads."""
    if "contact_slip_m" not in log.extra:
        return {}
    slip_m = log.extra["contact_slip_m"]
    slip_rad = log.extra["contact_slip_rad"]
    margin = log.extra["contact_margin"]
    true = log.extra.get("contact_margin_true")  # logs saved before it have none
    force = log.extra["contact_normal_force"]
    per_arm: dict[str, dict[str, float | int]] = {}
    for i, rec in enumerate(log.arms):
        if slip_m.shape[0] == 0 or np.all(np.isnan(slip_m[:, i])):
            continue
        per_arm[rec.name] = {
            "slip_max_m": float(np.nanmax(slip_m[:, i])),
            "slip_max_rad": float(np.nanmax(slip_rad[:, i])),
            "friction_margin_min": float(np.nanmin(margin[:, i])),
            "contact_lost_ticks": int(np.sum(force[:, i] < CONTACT_LOST_FORCE)),
        }
        if true is not None:
            column = true[:, i]
            per_arm[rec.name]["friction_margin_true_min"] = (
                float(np.nanmin(column)) if np.any(np.isfinite(column)) else float("nan")
            )
    if not per_arm:
        return {}
    worst = {
        "slip_max_m": max(a["slip_max_m"] for a in per_arm.values()),
        "slip_max_rad": max(a["slip_max_rad"] for a in per_arm.values()),
        "friction_margin_min": min(a["friction_margin_min"] for a in per_arm.values()),
        "contact_lost_ticks": max(int(a["contact_lost_ticks"]) for a in per_arm.values()),
    }
    if true is not None:
        values = np.array([a["friction_margin_true_min"] for a in per_arm.values()])
        finite = values[np.isfinite(values)]
        worst["friction_margin_true_min"] = float(np.min(finite)) if finite.size else math.nan
    return {**worst, "contacts": per_arm}


def compute_metrics(
    log: RunLog, extra: dict[str, Any] | None = None, limits: StatusLimits | None = None
) -> Metrics:
    """Metrics of a run (see the module docstring for definitions).

    Args:
        log: the run.
        extra: the controller report (:func:`coop_qp.reports.controller_report`).
        limits: the thresholds of the status (default :class:`~coop_qp.status.StatusLimits`).
    """
    limits = limits or StatusLimits()
    extra = extra or {}
    pos, rot = tracking_errors(log)
    t = log.t
    first = pos[t < (t[0] + WINDOW)] if t.size else pos
    last = pos[t > (t[-1] - WINDOW)] if t.size else pos
    f_int = np.sqrt(np.mean(np.sum(log.internal_wrenches[:, :, :3] ** 2, axis=2), axis=1))
    m_int = np.sqrt(np.mean(np.sum(log.internal_wrenches[:, :, 3:] ** 2, axis=2), axis=1))
    arms: dict[str, ArmMetrics] = {}
    saturated = np.zeros(log.ticks, dtype=bool)
    peak = 0.0
    for rec, tau in zip(log.arms, log.tau, strict=True):
        ratio = np.abs(tau) / rec.torque_limit
        saturated |= (
            np.any(ratio > limits.torque_ratio_max + 1e-9, axis=1) if ratio.size else saturated
        )
        arm_peak = _max(ratio) if ratio.size else float("nan")
        joint = int(np.unravel_index(np.argmax(ratio), ratio.shape)[1]) if ratio.size else -1
        arms[rec.name] = ArmMetrics(arm_peak, _rms(ratio), f"j{joint + 1}")
        peak = max(peak, arm_peak) if ratio.size else peak
    beyond = np.zeros(log.ticks, dtype=bool)
    excess_max = 0.0
    for rec, q in zip(log.arms, log.q, strict=True):
        if rec.position_lower is None or rec.position_upper is None or not q.size:
            continue
        excess = np.maximum(rec.position_lower - q, q - rec.position_upper)
        excess = np.where(np.isfinite(excess), excess, -np.inf)  # unlimited joints
        beyond |= np.any(excess > JOINT_LIMIT_TOLERANCE, axis=1)
        excess_max = max(excess_max, float(np.max(excess)))
    us = log.tick_time * 1e6
    pos_max, rot_max = _max(pos), _max(rot)
    verdict = judge(log.status, pos_max, rot_max, int(saturated.sum()), peak, extra, limits)
    return Metrics(
        task=log.task,
        controller=log.controller,
        allocator=log.allocator,
        status=verdict.status.value,
        ticks=log.ticks,
        duration_s=float(t[-1] - t[0]) if t.size else 0.0,
        position_error_rms_m=_rms(pos),
        position_error_max_m=pos_max,
        orientation_error_rms_rad=_rms(rot),
        orientation_error_max_rad=rot_max,
        position_error_rms_first_m=_rms(first),
        position_error_rms_last_m=_rms(last),
        internal_force_rms_N=_rms(f_int),
        internal_torque_rms_Nm=_rms(m_int),
        peak_torque_ratio=peak,
        saturated_ticks=int(saturated.sum()),
        tick_time_median_us=float(np.median(us)) if us.size else float("nan"),
        tick_time_p99_us=float(np.percentile(us, 99)) if us.size else float("nan"),
        arms=arms,
        status_detail=verdict.detail,
        violations=tuple(v.value for v in verdict.violations),
        extra={**contact_metrics(log), **extra},
        joint_limit_ticks=int(beyond.sum()),
        joint_limit_excess_max=max(excess_max, 0.0),
        internal_force_max_N=_max(np.abs(log.internal_wrenches[:, :, :3])),
        internal_torque_max_Nm=_max(np.abs(log.internal_wrenches[:, :, 3:])),
        fast_path=log.fast_path,
        fast_path_refusal=log.fast_path_refusal,
        reference_ticks=log.reference_ticks,
    )


def format_summary(m: Metrics) -> str:
    """A short, readable summary of a run for the terminal."""
    mm = 1e3
    lines = [
        f"task {safe_text(m.task)}: controller {safe_text(m.controller)}"
        + (f", allocator {safe_text(m.allocator)}" if m.allocator else "")
        + f" -- status {m.status}"
        + (f" ({m.status_detail})" if m.status_detail else ""),
        f"  {m.ticks} ticks ({m.duration_s:.2f} s simulated)",
        f"  object position error   rms {m.position_error_rms_m * mm:8.3f} mm   "
        f"max {m.position_error_max_m * mm:8.3f} mm",
        f"  object orientation err  rms {m.orientation_error_rms_rad:8.5f} rad  "
        f"max {m.orientation_error_max_rad:8.5f} rad",
        f"  internal wrench ({'pads' if 'contacts' in m.extra else 'welds'}) "
        f"rms {m.internal_force_rms_N:8.3f} N    "
        f"{m.internal_torque_rms_Nm:8.3f} N m",
        f"  peak |tau|/limit {m.peak_torque_ratio:.3f}   saturated ticks {m.saturated_ticks}"
        f"   joint-limit ticks {m.joint_limit_ticks}",
        f"  controller tick median {m.tick_time_median_us:.0f} us   "
        f"p99 {m.tick_time_p99_us:.0f} us   {path_summary(m)}",
        "  arm            peak |tau|/limit (joint)   rms |tau|/limit",
    ]
    for name, a in m.arms.items():
        lines.append(
            f"  {safe_text(name):<14} {a.peak_torque_ratio:10.3f} ({a.peak_joint:>3})      "
            f"{a.rms_torque_ratio:10.3f}"
        )
    for key, value in m.extra.items():
        if isinstance(value, float):
            lines.append(f"  {key}: {value:.6g}")
        elif isinstance(value, int | str):
            lines.append(f"  {key}: {value}")
    return "\n".join(lines)


def fully_compiled(m: Metrics) -> bool:
    """True when the controller's compiled path computed every tick of the run."""
    return m.fast_path is not None and m.reference_ticks == 0


def path_summary(m: Metrics) -> str:
    """Which code computed the ticks, in a few words (the summary's tick-time line)."""
    if fully_compiled(m):
        return f"compiled ({safe_text(m.fast_path or '')})"
    if m.fast_path_refusal == PATH_NOT_RECORDED:
        return "path not recorded"
    if m.fast_path is None:
        return "reference code"
    return f"compiled ({safe_text(m.fast_path)}), {m.reference_ticks} reference ticks"


def path_notice(m: Metrics) -> str | None:
    """One plain line when the run was not fully compiled: which ticks ran the readable
    reference code, why, and what they cost; None when the compiled path ran every tick."""
    if fully_compiled(m):
        return None
    cost = f"{m.tick_time_median_us:.0f} us a tick (median)"
    if m.fast_path is not None:
        return (
            f"{m.reference_ticks} of {m.ticks} ticks ran the readable reference code: the "
            f"compiled path {safe_text(m.fast_path)} declined them (an edge case such as a "
            f"singular matrix); the run's ticks took {cost}."
        )
    why = m.fast_path_refusal or "no reason given"
    if not JIT:
        why = f"the kernels are not compiled ({NOT_COMPILED})"
    return (
        f"no compiled path ran: {safe_text(why)}; the controller's readable code took {cost} "
        f"over {m.ticks} ticks (compiled ticks: docs/performance.md)."
    )


def record_compiled(record: Mapping[str, Any]) -> bool | None:
    """Whether a metrics record (``--json``, a store record) ran compiled on every tick;
    None for a record without the fields (stored before they were recorded) or of a run
    that could not be built."""
    if "fast_path" not in record or not isinstance(record.get("reference_ticks"), int):
        return None
    return record["fast_path"] is not None and record["reference_ticks"] == 0


def path_footnote(records: Sequence[Mapping[str, Any]], mark: str = "*") -> str | None:
    """The footnote of a table whose rows (metrics records with a ``strategy``) include
    runs that were not fully compiled: per reason, the strategies (``mark`` flags their
    rows); None when every run was compiled, or none records its path."""
    reasons: dict[str, list[str]] = {}
    for r in records:
        if record_compiled(r) is not False:
            continue
        if r["fast_path"] is not None:
            why = f"the compiled path {r['fast_path']} declined some ticks"
        else:
            why = str(r.get("fast_path_refusal") or "no reason given")
        names = reasons.setdefault(why, [])
        name = str(r.get("strategy", r.get("controller", "?")))
        if name not in names:
            names.append(name)
    if not reasons:
        return None
    parts = [
        f"{', '.join(map(safe_text, names))}: {safe_text(why)}" for why, names in reasons.items()
    ]
    lead = f"{mark} " if mark else ""
    return f"{lead}ticks by the readable reference code, not compiled: " + "; ".join(parts)


def json_default(value: Any) -> Any:
    """``json.dumps(default=...)`` for numpy arrays and scalars in metrics."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot write {type(value).__name__} as JSON")


def json_safe(value: Any) -> Any:
    """``value`` with numpy types unpacked and non-finite floats replaced by None.

    JSON has no NaN or infinity (``json.dumps`` would write the bare words ``NaN`` and
    ``Infinity``, which strict readers reject): a metric that has no value is ``null``.
    """
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, np.generic):
        return json_safe(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def to_json(value: Any) -> str:
    """Strict JSON text of metrics (non-finite numbers as ``null``), indented, newline-ended."""
    return json.dumps(json_safe(value), indent=2, allow_nan=False, default=json_default) + "\n"
