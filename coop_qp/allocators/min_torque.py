"""The limit-weighted minimum-torque split, in closed form.

Arm i's torque is ``tau_i = J_i^T F_oi + b_i`` [N m] (``b_i``: the base torques of the
:class:`~coop_qp.allocators.AllocationProblem`: own gravity, null-space and passive terms).
With ``W_i = diag(1 / taubar_i)`` [1/(N m)]:

    minimize    sum_i |W_i (J_i^T F_oi + b_i)|^2          (dimensionless)
    subject to  sum_i F_oi = F_o

The full torque is minimized, base torques included: it is what the limits see, so an arm
already busy holding itself takes less of the object. Stationarity of the Lagrangian,
``M_i F_oi + c_i = lambda`` with ``M_i = J_i W_i^2 J_i^T`` (6 x 6) and ``c_i = J_i W_i^2 b_i``,
and the sum give

    lambda = (sum_i M_i^-1)^-1 (F_o + sum_i M_i^-1 c_i),     F_oi = M_i^-1 (lambda - c_i).

``M_i`` is positive definite when ``J_i`` has full row rank (6 or more joints, away from a
singularity). ``M_i^-1`` is the arm's limit-weighted operational-space compliance: each arm
takes a share of ``F_o`` in proportion to how cheaply, in torque ratios, it produces it.

This is the adaptive paper's minimum-norm split (section 4, eqs. 4.14-4.20, corrected as in
:func:`coop_qp.models.grasp.min_norm_split`) generalized to N arms, mapped to joint torques
and weighted by the limits: for two arms whose grasp Jacobians are orthogonal (``|J^T u| =
|u|``: the paper's coordinates, where the wrench at the grasp is the joint-space
command), equal limits and ``b_i = 0`` the two coincide (tested).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from coop_qp.allocators.allocator import Allocation, AllocationProblem, Allocator
from coop_qp.exceptions import SingularConfigurationError


class MinTorqueAllocator(Allocator):
    """Minimum of the summed squared torque ratios, base torques included, in closed form."""

    name = "min_torque"

    def allocate(self, problem: AllocationProblem) -> Allocation:
        bases = problem.base_torques or tuple(np.zeros(J.shape[1]) for J in problem.jacobians)
        rhs = np.empty((6, 7))
        rhs[:, :6] = np.eye(6)
        compliances = []  # per arm [M_i^-1 | M_i^-1 c_i]
        for i, (J, limit, base) in enumerate(
            zip(problem.jacobians, problem.torque_limits, bases, strict=True)
        ):
            WJt = J.T / np.asarray(limit, dtype=float)[:, None]  # W_i J_i^T, (n_i, 6)
            rhs[:, 6] = WJt.T @ (base / limit)  # c_i = J_i W_i^2 b_i
            try:
                factor = scipy.linalg.cho_factor(WJt.T @ WJt, check_finite=False)
            except np.linalg.LinAlgError:
                raise SingularConfigurationError(
                    "the limit-weighted Jacobian product J W^2 J^T",
                    float(np.linalg.cond(WJt)) ** 2,
                    f"arm {i}",
                ) from None
            compliances.append(scipy.linalg.cho_solve(factor, rhs, check_finite=False))
        total: np.ndarray = sum(compliances, np.zeros_like(compliances[0]))
        lam = scipy.linalg.cho_solve(
            scipy.linalg.cho_factor(total[:, :6], check_finite=False),
            problem.F_o + total[:, 6],
            check_finite=False,
        )
        wrenches = np.array([C[:, :6] @ lam - C[:, 6] for C in compliances])
        return Allocation(wrenches=wrenches)
