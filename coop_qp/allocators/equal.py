"""The baseline: every arm takes the same share, ``F_oi = F_o / N``."""

from __future__ import annotations

import numpy as np

from coop_qp.allocators.allocator import Allocation, AllocationProblem, Allocator


class EqualAllocator(Allocator):
    """``alpha_i = 1/N``."""

    name = "equal"

    def allocate(self, problem: AllocationProblem) -> Allocation:
        alpha = np.full(problem.n_arms, 1.0 / problem.n_arms)
        return Allocation(wrenches=alpha[:, None] * problem.F_o[None, :], alpha=alpha)
