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
command), equal limits and ``b_i = 0`` the two coincide (tested). The split is the block
:func:`min_torque_split`.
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
from coop_qp.exceptions import SingularConfigurationError
from coop_qp.kernels import jit
from coop_qp.kernels.linalg import OK, SINGULAR, cho_solve, chol, mm, mv


@jit
def min_torque_split(
    problem: tuple, options: np.ndarray, wrenches: np.ndarray, alpha: np.ndarray
) -> int:
    """``F_oi = M_i^-1 (lambda - c_i)`` (module docstring; :data:`~coop_qp.allocators.
    allocator.SplitBlock`); ``SINGULAR`` if an ``M_i`` or ``sum_i M_i^-1`` is singular."""
    problem = SplitInput(*problem)
    N = problem.J.shape[0]
    L = np.zeros((6, 6))
    compliance = np.zeros((N, 6, 7))  # per arm [M_i^-1 | M_i^-1 c_i]
    for i in range(N):
        n = problem.dofs[i]
        WJt = np.empty((n, 6))  # W_i J_i^T
        for a in range(n):
            WJt[a] = problem.J[i, :, a] / problem.taubar[i, a]
        rhs = np.zeros((6, 7))
        rhs[:, 0:6] = np.eye(6)
        rhs[:, 6] = mv(WJt.T, problem.base[i, :n] / problem.taubar[i, :n])  # c_i
        if not chol(mm(WJt.T, WJt), 6, L):
            return SINGULAR
        cho_solve(L, 6, rhs)
        compliance[i] = rhs
    total = np.zeros((6, 7))
    for i in range(N):
        total += compliance[i]
    if not chol(total[:, 0:6].copy(), 6, L):
        return SINGULAR
    lam = np.zeros((6, 1))
    lam[:, 0] = problem.F_o + total[:, 6]
    cho_solve(L, 6, lam)
    for i in range(N):
        wrenches[i] = mv(compliance[i, :, 0:6], lam[:, 0]) - compliance[i, :, 6]
    return OK


class MinTorqueAllocator(Allocator):
    """Minimum of the summed squared torque ratios, base torques included, in closed form."""

    name = "min_torque"

    def compiled_split(self) -> CompiledSplit:
        return CompiledSplit(min_torque_split, np.zeros(0))

    def allocate(self, problem: AllocationProblem) -> Allocation:
        status, allocation = run_split(self.compiled_split(), problem)
        if status == OK:
            return allocation
        arm, WJt = "all arms", np.zeros((1, 6))
        for i, (J, limit) in enumerate(zip(problem.jacobians, problem.torque_limits, strict=True)):
            WJt = J.T / np.asarray(limit, dtype=float)[:, None]  # W_i J_i^T, (n_i, 6)
            if np.linalg.matrix_rank(WJt) < 6:
                arm = f"arm {i}"
                break
        raise SingularConfigurationError(
            "the limit-weighted Jacobian product J W^2 J^T", float(np.linalg.cond(WJt)) ** 2, arm
        )
