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
"""

from __future__ import annotations

import numpy as np

from coop_qp.allocators.allocator import Allocation, AllocationProblem, Allocator
from coop_qp.allocators.alpha import alpha_from_ratios, effort_ratios


class AlphaLoadAllocator(Allocator):
    """Own effector dynamics per arm plus the equal-effort alpha shares of the load."""

    name = "alpha_load"

    def allocate(self, problem: AllocationProblem) -> Allocation:
        load = np.asarray(problem.load_wrench, dtype=float)
        alpha = alpha_from_ratios(effort_ratios(problem, load))
        wrenches = np.array(problem.own_wrenches, dtype=float) + alpha[:, None] * load[None, :]
        return Allocation(wrenches=wrenches, alpha=alpha)
