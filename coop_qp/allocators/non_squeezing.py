"""Non-squeezing load distribution (Erhart and Hirche, IEEE T-RO 2015).

Each arm produces its own effector dynamics ``Lambda_i F* + mu_i + p_i`` and the share of
the object's wrench that the non-squeezing inverse ``W^+`` gives its grasp (see
:mod:`coop_qp.models.grasp`), moved to the operational point. With an exact model this commands
no internal wrench at all. The split is the block :func:`non_squeezing_split`.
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
from coop_qp.kernels import jit
from coop_qp.kernels.linalg import OK, cross
from coop_qp.models.grasp import non_squeezing_shares


@jit
def non_squeezing_split(
    problem: tuple, options: np.ndarray, wrenches: np.ndarray, alpha: np.ndarray
) -> int:
    """``F_oi = own_i + W(p_i - O) (W^+ F_l)_i`` (:data:`~coop_qp.allocators.allocator.
    SplitBlock`): grasp i's non-squeezing share, about ``p_i``, moved to the point O."""
    problem = SplitInput(*problem)
    shares = non_squeezing_shares(problem.points, problem.point, problem.load)
    for i in range(shares.shape[0]):
        f = shares[i, 0:3]
        wrenches[i, 0:3] = problem.own[i, 0:3] + f
        wrenches[i, 3:6] = (
            problem.own[i, 3:6] + shares[i, 3:6] + cross(problem.points[i] - problem.point, f)
        )
    return OK


class NonSqueezingAllocator(Allocator):
    """Own dynamics plus the non-squeezing share of the load."""

    name = "non_squeezing"
    contact_squeeze = False  # by definition: no internal force, also on friction grasps

    def compiled_split(self) -> CompiledSplit:
        return CompiledSplit(non_squeezing_split, np.zeros(0))

    def allocate(self, problem: AllocationProblem) -> Allocation:
        return run_split(self.compiled_split(), problem)[1]
