"""The minimax QP allocator: share ``F_o`` so that the largest torque ratio is smallest.

The allocator counterpart of the ``qp_minimax`` controller (:mod:`coop_qp.controllers.qp`),
over the shares only. Variables: ``F_oi`` (6 per arm) [N; N m] at the operational point O,
world axes, and the peak ratio ``t`` [-]; ``tau_i = J_i^T F_oi + base_i`` [N m] includes each
arm's gravity, null-space and passive terms (:class:`~coop_qp.allocators.AllocationProblem`).

    minimize    w_t t + w_e sum_ij (tau_ij / taubar_ij)^2 + eps (|F / f_ref|^2 + t^2)
    subject to  sum_i F_oi = F_o                          (TRACKING: gives way first)
                -t <= tau_ij / taubar_ij <= t,  0 <= t <= 1   (hard: the torque limits)
                |(P F_c)_k| <= bound_k                    (INTERNAL_WRENCH)

with ``F_c`` and ``P`` as in :mod:`~coop_qp.allocators.qp`. The minimax problem alone is a
linear program whose optimum is rarely unique (only the joints at the peak are fixed); the
small effort term picks the least-effort optimum and keeps the Hessian positive definite. It
costs at most ``w_e / w_t sum (tau/taubar)^2`` of the peak, evaluated at any exact minimax
optimum (tested against an LP). This is the question alpha's equal effort approximates
(Khatib 1988, eqs. 30-37), asked with the torques the arms need for themselves included.
If no relaxation solves, the alpha allocation is returned and the failure counted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coop_qp.allocators.allocator import AllocationProblem
from coop_qp.allocators.qp import (
    TORQUE_MARGIN,
    GraspLimits,
    GraspQPAllocator,
    WeldQP,
    add_grasp_constraints,
    add_sum_equality,
    share_blocks,
    torque_ratio_rows,
)
from coop_qp.qp.builder import ProblemBuilder
from coop_qp.qp.problem import INF, Block, QPProblem


@dataclass(frozen=True)
class QPMinimaxAllocatorSettings(GraspLimits):
    """Settings of :class:`QPMinimaxAllocator` (the registry builds it with these defaults),
    beside the :class:`~coop_qp.allocators.qp.GraspLimits`.

    Attributes:
        peak_weight: ``w_t``, weight of the peak ratio ``t`` [-].
        effort_weight: ``w_e``, weight of ``sum (tau/taubar)^2`` [-]; ``<< w_t``: it only
            breaks ties between minimax optima.
        regularization: ``eps`` [-], ``f_ref = max(|f_o|, 1 N)``.
    """

    peak_weight: float = 1.0
    effort_weight: float = 1e-2
    regularization: float = 1e-8

    def __post_init__(self) -> None:
        for name in ("peak_weight", "effort_weight", "regularization"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(
                    f"QPMinimaxAllocatorSettings.{name} must be positive, got {value!r}."
                )


def minimax_problem(
    problem: AllocationProblem,
    settings: QPMinimaxAllocatorSettings,
    internal_rows: np.ndarray | None = None,
) -> QPProblem:
    """The minimax allocation QP of one tick (module docstring) over ``[F_o1..F_oN, t]``;
    ``internal_rows`` are the bounded rows of the internal-wrench projector."""
    n_shares = 6 * problem.n_arms
    n = n_shares + 1
    t = slice(n_shares, n)
    b = ProblemBuilder(n, (*share_blocks(problem.n_arms), Block("t", n_shares, n)))
    f_ref = add_sum_equality(b, problem)
    M, r0 = torque_ratio_rows(problem, n)
    peak = np.zeros_like(M)
    peak[:, n_shares] = 1.0
    free = np.full(r0.size, INF)
    b.add_inequality("peak_upper", M - peak, -free, -r0)
    b.add_inequality("peak_lower", M + peak, -r0, free)
    b.set_bounds(t, 0.0, 1.0 - TORQUE_MARGIN)
    add_grasp_constraints(b, problem, settings, internal_rows)
    b.add_linear(t, settings.peak_weight)
    b.add_least_squares_full(M, -r0, settings.effort_weight)
    b.add_diagonal(slice(0, n_shares), settings.regularization / f_ref**2)
    b.add_diagonal(t, settings.regularization)
    return b.build()


class QPMinimaxAllocator(GraspQPAllocator):
    """The largest torque ratio minimized, under the torque limits and internal-wrench bounds.

    Args:
        settings: weights, bounds and solver; defaults are what ``allocator = "qp_minimax"``
            uses.
    """

    name = "qp_minimax"
    settings: QPMinimaxAllocatorSettings

    def __init__(self, settings: QPMinimaxAllocatorSettings | None = None) -> None:
        super().__init__(settings or QPMinimaxAllocatorSettings())

    def qp(self, problem: AllocationProblem, internal_rows: np.ndarray) -> QPProblem:
        return minimax_problem(problem, self.settings, internal_rows)

    def weld_qp(self, problem: AllocationProblem, internal_rows: np.ndarray) -> WeldQP:
        s = self.settings
        dofs = [J.shape[1] for J in problem.jacobians]
        return WeldQP(dofs, internal_rows, s.effort_weight, s.regularization, s.peak_weight)
