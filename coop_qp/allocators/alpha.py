"""Khatib's closed-form allocation (Khatib 1988, eqs. 30-37).

``F_oi = alpha_i F_o``. With ``r_i = max_j |(J_i^T F_o)_j| / taubar_ij`` the effort arm i would
need to produce ``F_o`` alone, equal effort ``alpha_i r_i = const`` gives
``alpha_i = beta_i / sum beta``, ``beta_i = prod_{k != i} r_k`` (eq. 36), i.e.
``alpha_i = (1/r_i) / sum_k (1/r_k)``, computed in that form (the product overflows and
divides zero by zero).

Edge cases:

* ``F_o = 0`` (every ``r_i = 0``): equal shares (any split gives zero torques).
* some ``r_i = 0`` (``F_o`` costs those arms no torque): they share ``F_o`` equally, the
  others get 0 (the limit of the formula as those ``r_i -> 0``).
* an arm that cannot help (``r_i`` not finite): ``alpha_i = 0``; if none can, ValueError.

Note what the paper leaves out: ``r_i`` ignores the torques each arm needs for its own
gravity and inertia, so an allocation that is equal effort on paper can still saturate one
arm.

The split is the block :func:`alpha_split` (compiled where numba is installed); the edge cases
are handled by the readable :func:`alpha_from_ratios`.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from coop_qp.allocators.allocator import (
    Allocation,
    AllocationProblem,
    Allocator,
    CompiledSplit,
    SplitInput,
    run_split,
)
from coop_qp.kernels import jit
from coop_qp.kernels.linalg import EDGE_CASE, OK, mv


@jit
def ratios(J: np.ndarray, dofs: np.ndarray, taubar: np.ndarray, wrench: np.ndarray) -> np.ndarray:
    """``r_i`` (N,): ``max_j |(J_i^T F)_j| / taubar_ij`` for stacked Jacobians ``J`` (N, 6, m),
    limits ``taubar`` (N, m) [N m] and the wrench ``F`` (6,) [N; N m] (NaN if one is NaN)."""
    N = J.shape[0]
    r = np.zeros(N)
    for i in range(N):
        n = dofs[i]
        torque = mv(J[i, :, :n].T, wrench)
        ri = 0.0
        for a in range(n):
            v = abs(torque[a]) / taubar[i, a]
            if v > ri or v != v:
                ri = v
        r[i] = ri
    return r


@jit
def equal_effort_shares(r: np.ndarray, alpha: np.ndarray) -> bool:
    """``alpha <- (1/r_i) / sum_k (1/r_k)`` (eq. 36); False (``alpha`` untouched) in the edge
    cases of the module docstring (a zero, infinite or NaN ratio)."""
    if not (r.min() > 0.0 and r.max() < np.inf):
        return False
    inv = 1.0 / r
    alpha[:] = inv / inv.sum()
    return True


@jit
def alpha_split(
    problem: tuple, options: np.ndarray, wrenches: np.ndarray, alpha: np.ndarray
) -> int:
    """``F_oi = alpha_i F_o`` with the equal-effort shares (:data:`~coop_qp.allocators.
    allocator.SplitBlock`); ``EDGE_CASE`` where :func:`equal_effort_shares` declines."""
    problem = SplitInput(*problem)
    r = ratios(problem.J, problem.dofs, problem.taubar, problem.F_o)
    if not equal_effort_shares(r, alpha):
        return EDGE_CASE
    for i in range(alpha.shape[0]):
        wrenches[i] = alpha[i] * problem.F_o
    return OK


def effort_ratios(problem: AllocationProblem, wrench: np.ndarray | None = None) -> np.ndarray:
    """``r_i`` (N,): largest torque ratio arm i would need to produce ``wrench`` (default
    ``F_o``) [N; N m] at the operational point alone."""
    F = problem.F_o if wrench is None else wrench
    s = SplitInput.of(problem)
    return ratios(s.J, s.dofs, s.taubar, np.asarray(F, dtype=float))


def alpha_from_ratios(r: npt.ArrayLike) -> np.ndarray:
    """Shares ``alpha`` (N,) from effort ratios ``r`` (N,), edge cases as in the module doc."""
    r = np.asarray(r, dtype=float)
    alpha = np.zeros(r.size)
    if equal_effort_shares(r, alpha):
        return alpha
    if np.any(r < 0) or np.any(np.isnan(r)):
        raise ValueError(f"effort ratios must be non-negative, got {r}.")
    finite = np.isfinite(r)
    if not np.any(finite):
        raise ValueError("no arm can produce the object wrench (every effort ratio is infinite).")
    scale = np.max(r[finite])
    if scale == 0.0:
        return finite / finite.sum()
    zero = finite & (r <= scale * 1e-15)
    if np.any(zero):
        return zero / zero.sum()
    inv = np.where(finite, scale / np.where(finite, r, 1.0), 0.0)
    return inv / inv.sum()


def alpha_beta_form(r: npt.ArrayLike) -> np.ndarray:
    """The paper's product form (eq. 36), for reference and tests only (overflows)."""
    r = np.asarray(r, dtype=float)
    beta = np.array([np.prod(np.delete(r, i)) for i in range(r.size)])
    return beta / beta.sum()


class AlphaAllocator(Allocator):
    """Equal-effort closed-form shares ``alpha_i proportional to 1/r_i``."""

    name = "alpha"

    def compiled_split(self) -> CompiledSplit:
        return CompiledSplit(alpha_split, np.zeros(0), shares=True)

    def allocate(self, problem: AllocationProblem) -> Allocation:
        status, allocation = run_split(self.compiled_split(), problem)
        if status == OK:
            return allocation
        alpha = alpha_from_ratios(effort_ratios(problem))
        return Allocation(wrenches=alpha[:, None] * problem.F_o[None, :], alpha=alpha)
