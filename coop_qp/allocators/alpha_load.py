"""Khatib's alpha applied to the object's share only.

``F_o = F_l + sum_j own_j`` (:class:`~coop_qp.allocators.AllocationProblem`): the object's
wrench ``F_l = Lambda_l F* + mu_l + p_l`` and, per arm, its own effector dynamics
``own_j = Lambda_j F* + mu_j (+ p_j)`` [N; N m], at the operational point, world axes.
Alpha as printed (Khatib 1988, eqs. 30-37) shares all of ``F_o``, so arm i's grasp carries
``alpha_i sum_j own_j - own_i`` of the other arms' dynamics through the object: an internal
wrench whenever the arms differ or alpha is not uniform. Here each arm produces its own
dynamics itself and alpha shares the load:

    F_oi = own_i + alpha_i F_l,    alpha_i = (1/r_i) / sum_k (1/r_k),
    r_i = max_j |(J_i^T F_l)_j| / taubar_ij

(the equal-effort shares of :mod:`~coop_qp.allocators.alpha`, computed for ``F_l`` instead of
``F_o``; same edge cases). The grasp wrench ``F_oi - own_i = alpha_i F_l`` is a share of the
object's wrench only; it can still hold an internal part (shares of one wrench about O moved to
different grasps are not the non-squeezing ones), measured in ``docs/allocators.md``.
The split is the block :func:`alpha_load_split`.
"""

from __future__ import annotations

import numpy as np

from coop_qp.allocators.allocator import (
    Allocation,
    AllocationProblem,
    Allocator,
    CompiledSplit,
    SplitInput,
    run_split,
)
from coop_qp.allocators.alpha import alpha_from_ratios, effort_ratios, equal_effort_shares, ratios
from coop_qp.kernels import jit
from coop_qp.kernels.linalg import EDGE_CASE, OK


@jit
def alpha_load_split(
    problem: tuple, options: np.ndarray, wrenches: np.ndarray, alpha: np.ndarray
) -> int:
    """``F_oi = own_i + alpha_i F_l`` (:data:`~coop_qp.allocators.allocator.SplitBlock`);
    ``EDGE_CASE`` where the equal-effort shares decline."""
    problem = SplitInput(*problem)
    r = ratios(problem.J, problem.dofs, problem.taubar, problem.load)
    if not equal_effort_shares(r, alpha):
        return EDGE_CASE
    for i in range(alpha.shape[0]):
        wrenches[i] = problem.own[i] + alpha[i] * problem.load
    return OK


class AlphaLoadAllocator(Allocator):
    """Own effector dynamics per arm plus the equal-effort alpha shares of the load."""

    name = "alpha_load"

    def compiled_split(self) -> CompiledSplit:
        return CompiledSplit(alpha_load_split, np.zeros(0), shares=True)

    def allocate(self, problem: AllocationProblem) -> Allocation:
        status, allocation = run_split(self.compiled_split(), problem)
        if status == OK:
            return allocation
        load = np.asarray(problem.load_wrench, dtype=float)
        alpha = alpha_from_ratios(effort_ratios(problem, load))
        wrenches = np.array(problem.own_wrenches, dtype=float) + alpha[:, None] * load[None, :]
        return Allocation(wrenches=wrenches, alpha=alpha)
