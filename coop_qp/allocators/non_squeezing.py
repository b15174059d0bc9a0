"""Non-squeezing load distribution (Erhart and Hirche, IEEE T-RO 2015).

Each arm produces its own effector dynamics ``Lambda_i F* + mu_i + p_i`` and the share of
the object's wrench that the non-squeezing inverse ``W^+`` gives its grasp (see
:mod:`coop_qp.models.grasp`), moved to the operational point. With an exact model this commands
no internal wrench at all.
"""

from __future__ import annotations

import numpy as np

from coop_qp.allocators.allocator import Allocation, AllocationProblem, Allocator
from coop_qp.models.grasp import non_squeezing_inverse
from coop_qp.spatial import wrench_shift


class NonSqueezingAllocator(Allocator):
    """Own dynamics plus the non-squeezing share of the load."""

    name = "non_squeezing"
    contact_squeeze = False  # by definition: no internal force, also on friction grasps

    def allocate(self, problem: AllocationProblem) -> Allocation:
        pts = problem.grasp_points
        shares = (non_squeezing_inverse(pts, problem.point) @ problem.load_wrench).reshape(-1, 6)
        out = np.empty((problem.n_arms, 6))
        for i, own in enumerate(problem.own_wrenches):
            # Grasp wrench about p_i -> about the operational point (moment arm p_i - point).
            out[i] = own + wrench_shift(pts[i] - problem.point) @ shares[i]
        return Allocation(wrenches=out)
