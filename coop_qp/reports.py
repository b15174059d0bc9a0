"""What a run reports beside the common metrics, computed from its log and parameters.

Controllers map state to torques and keep no run record; the figures a run reports about a
strategy (QP iterations and relaxations, adaptive estimates against the truth, internal-force
errors against the desired squeeze) are computed here from the :class:`RunLog`, which holds
every series the controller and its allocator emitted per tick and the true object the
simulator moved.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin

from coop_qp.controllers.adaptive import (
    AdaptiveParams,
    DesiredSqueeze,
    estimate_support,
    internal_error,
)
from coop_qp.controllers.qp import QPParams
from coop_qp.metrics import WINDOW
from coop_qp.models.grasp import InternalSplit, squeeze_wrench, two_arm_projector
from coop_qp.models.regressor import inertial_from_parameters, is_physically_consistent
from coop_qp.qp.daqp_solver import stage_backends
from coop_qp.qp.relaxation import RELAXATION_ORDER
from coop_qp.qp.solver import Backend
from coop_qp.simulation.log import RunLog


def controller_report(log: RunLog, params: object) -> dict[str, Any]:
    """The strategy-specific figures of a run whose controller had ``params``."""
    if isinstance(params, AdaptiveParams):
        return adaptive_report(log, params)
    if isinstance(params, QPParams):
        return qp_report(log, params)
    if "qp_iterations" in log.extra:  # an allocator that solves a QP every tick
        return qp_allocator_report(log)
    return {}


def adaptive_report(log: RunLog, params: AdaptiveParams) -> dict[str, Any]:
    """Final estimates against the truth, and the internal-force error measured at the welds."""
    out: dict[str, Any] = {
        "adaptation": params.adaptation,
        "internal_split": params.internal_split.value,
        "motion_split": params.motion_split.value,
    }
    frozen = log.extra.get("adaptation_frozen")
    if frozen is not None:
        out["adaptation_frozen_ticks"] = int(np.nansum(frozen))
    theta = log.extra.get("theta_hat")
    if theta is not None and len(theta):
        final = theta[-1]
        m, c, inertia = inertial_from_parameters(final)
        out["estimates"] = {"mass_kg": m, "com_m": c, "inertia_kgm2": inertia}
        # The set the controller projects on: J >= 0, the mass inside the box (and the
        # declared ellipsoid), the mass bound.
        support = estimate_support(params, log.object_size)
        out["estimates_physically_consistent"] = is_physically_consistent(final, support=support)

        out["mass_estimate_kg"] = m
    truth = log.truth
    if truth is not None:
        out["truth"] = {"mass_kg": truth.mass, "com_m": truth.com, "inertia_kgm2": truth.inertia}
        out["mass_true_kg"] = truth.mass
        if "mass_estimate_kg" in out:
            out["mass_error_relative"] = abs(out["mass_estimate_kg"] - truth.mass) / truth.mass
    f_d = DesiredSqueeze(params.f_d, params.f_d_amplitude, params.f_d_frequency, params.f_d_ramp)
    out.update(internal_force_figures(log, f_d, params.internal_split))
    return out


def internal_force_figures(
    log: RunLog, f_d: Callable[[float], float], split: InternalSplit = InternalSplit.PAPER
) -> dict[str, float]:
    """RMS internal-force error [N] (and moment [N m]) over the first and last 2 s.

    Per tick: ``e_f = P F_c - f_d`` with ``F_c`` the weld wrenches MuJoCo applied (the log)
    and ``P`` (of ``split``) of the logged grasp points; its size is the RMS over the two
    grasps of the force (moment) part; then RMS over the window.
    """
    n = log.ticks
    if n == 0 or len(log.arms) != 2:
        return {}
    f_err = np.zeros(n)
    m_err = np.zeros(n)
    grasps = [pin.SE3(a.grasp[:3, :3], a.grasp[:3, 3]) for a in log.arms]
    for k in range(n):
        pose = pin.SE3(log.object_pose[k][:3, :3], log.object_pose[k][:3, 3])
        p_1, p_2 = (pose * grasps[0]).translation, (pose * grasps[1]).translation
        target = squeeze_wrench(p_1, p_2, f_d(float(log.t[k])))
        _, e = internal_error(log.grasp_wrenches[k], two_arm_projector(split, p_1, p_2), target)
        e = e.reshape(2, 6)
        f_err[k] = np.sqrt(np.mean(np.sum(e[:, :3] ** 2, axis=1)))
        m_err[k] = np.sqrt(np.mean(np.sum(e[:, 3:] ** 2, axis=1)))
    t = log.t
    first = t < t[0] + WINDOW
    last = t > t[-1] - WINDOW

    def rms(x: np.ndarray) -> float:
        return float(np.sqrt(np.mean(x**2))) if x.size else float("nan")

    f_d_last = np.array([f_d(float(x)) for x in t[last]])
    return {
        "f_d_N": rms(f_d_last),
        "internal_force_error_rms_N": rms(f_err[last]),
        "internal_force_error_rms_first_N": rms(f_err[first]),
        "internal_moment_error_rms_Nm": rms(m_err[last]),
    }


def qp_report(log: RunLog, params: QPParams) -> dict[str, Any]:
    """QP figures of a run: iterations, solve times, relaxed and failed ticks, and the
    internal wrench measured in MuJoCo (welds) against its bounds."""
    ex = log.extra
    hard, stages = stage_backends(params.solver, minimax=log.controller == "qp_minimax")
    solver = hard.value if hard is stages else f"{hard.value} (relaxation: {stages.value})"
    if log.controller == "qp_minimax" and params.solver is Backend.AUTO:
        solver += " (proxqp retries a stage daqp fails)"
    out: dict[str, Any] = {
        "qp_solver": solver,
        "qp_torques": params.torques.value,
    }
    if "qp_iterations" in ex and ex["qp_iterations"].size:
        it = ex["qp_iterations"].reshape(-1)
        us = ex["qp_solve_time_us"].reshape(-1)
        out.update(
            qp_iterations_median=float(np.median(it)),
            qp_iterations_max=int(np.max(it)),
            qp_solve_time_median_us=float(np.median(us)),
            qp_solve_time_p99_us=float(np.percentile(us, 99)),
            qp_relaxed_ticks=int(np.sum(ex["qp_relaxed"] > 0.5)),
            qp_failed_ticks=int(np.sum(ex["qp_failed"] > 0.5)),
        )
        if "qp_budget_exceeded" in ex:
            out["budget_exceeded_ticks"] = int(np.sum(ex["qp_budget_exceeded"] > 0.5))
            out["tick_time_max_us"] = float(np.max(log.tick_time) * 1e6)
        mask = ex["qp_relaxed_priorities"]
        # Logs saved before the friction cones have one column fewer.
        for k, prio in enumerate(RELAXATION_ORDER[: mask.shape[1]]):
            out[f"qp_relaxed_ticks_{prio.name.lower()}"] = int(np.sum(mask[:, k] > 0.5))
    bounds = (params.internal_force_max, params.internal_moment_max)
    out.update(internal_bound_report(log, bounds if params.internal_wrench_bounds else None))
    return out


def internal_bound_report(log: RunLog, bounds: tuple[float, float] | None) -> dict[str, Any]:
    """The internal wrench measured in MuJoCo (welds) against the per-axis bounds a QP
    enforced: the peaks, the bounds and the ticks over them (what
    :func:`~coop_qp.status.judge` turns into ``bound_exceeded``).

    Args:
        log: the run; its ``internal_wrenches`` are the measured non-squeezing split.
        bounds: (force [N], moment [N m]) per component and grasp, or None (no bounds). With
            friction pads the cones replace the per-axis bounds (contact metrics), so none
            are reported.
    """
    internal = log.internal_wrenches
    if not internal.size:
        return {}
    out: dict[str, Any] = {
        "internal_force_peak_N": float(np.max(np.abs(internal[:, :, :3]))),
        "internal_moment_peak_Nm": float(np.max(np.abs(internal[:, :, 3:]))),
    }
    if bounds is not None and "contact_margin" not in log.extra:
        force, moment = bounds
        out["internal_force_bound_N"] = force
        out["internal_moment_bound_Nm"] = moment
        over = np.any(np.abs(internal[:, :, :3]) > force, axis=(1, 2)) | np.any(
            np.abs(internal[:, :, 3:]) > moment, axis=(1, 2)
        )
        out["internal_bound_exceeded_ticks"] = int(np.sum(over))
    return out


def _allocator_bounds(log: RunLog) -> tuple[float, float] | None:
    """The per-axis internal bounds of a QP allocator, from the run's provenance (its
    recorded settings), or None (not recorded, or off)."""
    settings = (log.provenance or {}).get("allocator_params", {}).get("settings", {})
    force, moment = settings.get("internal_force"), settings.get("internal_moment")
    if isinstance(force, int | float) and isinstance(moment, int | float):
        return float(force), float(moment)
    return None


def qp_allocator_report(log: RunLog) -> dict[str, Any]:
    """Calls, relaxed and failed solves, iterations and solve time of a QP allocator, and
    the internal wrench measured in MuJoCo against the allocator's bounds (read from the
    run's provenance: the settings it ran with)."""
    ex = log.extra
    it = ex["qp_iterations"].reshape(-1)
    us = ex["qp_solve_time_us"].reshape(-1)
    return {
        "qp_allocator_calls": int(it.size),
        "qp_relaxed_ticks": int(np.sum(ex["qp_relaxed"] > 0.5)),
        "qp_failed_ticks": int(np.sum(ex["qp_failed"] > 0.5)),
        "qp_iterations_median": float(np.median(it)) if it.size else float("nan"),
        "qp_solve_time_median_us": float(np.median(us)) if us.size else float("nan"),
        **internal_bound_report(log, _allocator_bounds(log)),
    }
