"""The Moore-Penrose split: the load shared by the pseudo-inverse of the grasp matrix.

Each arm produces its own effector dynamics ``own_i = Lambda_i F* + mu_i + p_i`` itself (as in
:mod:`~coop_qp.allocators.non_squeezing`), and the object's wrench ``F_l`` (``load_wrench``) is
shared by the grasp wrenches of least summed squares:

    minimize    sum_i |f_i|^2 + |n_i / L|^2        (f_i [N], n_i [N m] about grasp point p_i)
    subject to  W F_c = F_l,                        F_c = W^+ F_l = W^T (W W^T)^-1 F_l

with ``W`` the grasp matrix (paper 2, eq. 2.3; :func:`coop_qp.models.grasp.grasp_matrix`).
``F_oi = own_i + W(p_i - O) F_c,i`` moves grasp i's wrench to the operational point O.

Reference point and unit of length. ``W`` is taken about the grasp centroid, and the result
does not depend on that choice: another reference multiplies ``W`` and ``F_l`` by the same
invertible wrench shift, so the feasible set and the cost, both over wrenches about the grasp
points, stay the same (tested). The unit of length does matter: the cost adds N^2 to
(N m)^2, so ``L`` is the length whose moment counts like one newton. Plain Moore-Penrose in SI
units is ``L = 1 m`` (the default); in millimetres (``L = 1 mm``) moments cost 10^6 times more
and the split changes (tested). The non-squeezing split is free of that choice, which is why
the package uses it to define the internal wrench; this allocator is the textbook baseline.
The ``W W^T`` system (6 x 6, positive definite for any grasp points) is solved by Cholesky.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from coop_qp.allocators.allocator import Allocation, AllocationProblem, Allocator
from coop_qp.models.grasp import grasp_matrix
from coop_qp.spatial import wrench_shift


def pinv_grasp_wrenches(
    load_wrench: np.ndarray, grasp_points: np.ndarray, length_unit: float = 1.0
) -> np.ndarray:
    """``F_c = W^+ F_l`` (N, 6) in the unit of length ``length_unit`` [m].

    Args:
        load_wrench: (6,) the wrench on the object [N; N m] about the grasp centroid.
        grasp_points: (N, 3) grasp points [m], world.
        length_unit: ``L`` [m] (module docstring), positive.

    Returns:
        Per grasp, the wrench [N; N m] about its grasp point, world axes.
    """
    if not np.isfinite(length_unit) or length_unit <= 0:
        raise ValueError(f"length_unit must be a positive length [m], got {length_unit!r}.")
    pts = np.asarray(grasp_points, dtype=float)
    # In the unit L: positions r / L, moments n / L; W keeps its form.
    W = grasp_matrix(pts / length_unit, pts.mean(axis=0) / length_unit)
    F_l = np.asarray(load_wrench, dtype=float).copy()
    F_l[3:] /= length_unit
    y = scipy.linalg.cho_solve(scipy.linalg.cho_factor(W @ W.T, check_finite=False), F_l)
    F_c = (W.T @ y).reshape(-1, 6)
    F_c[:, 3:] *= length_unit
    return F_c


class PinvAllocator(Allocator):
    """Own dynamics plus the Moore-Penrose share of the load (least squared grasp wrenches).

    Args:
        length_unit: the unit of length ``L`` [m] of the squared-wrench cost (module
            docstring); 1 m is the plain Moore-Penrose inverse in SI units.
    """

    name = "pinv"

    def __init__(self, length_unit: float = 1.0) -> None:
        if not np.isfinite(length_unit) or length_unit <= 0:
            raise ValueError(f"length_unit must be a positive length [m], got {length_unit!r}.")
        self.length_unit = float(length_unit)

    def allocate(self, problem: AllocationProblem) -> Allocation:
        pts = np.asarray(problem.grasp_points, dtype=float)
        centroid = pts.mean(axis=0)
        # F_l about O -> about the centroid (moment arm O - centroid).
        F_l = wrench_shift(problem.point - centroid) @ problem.load_wrench
        shares = pinv_grasp_wrenches(F_l, pts, self.length_unit)
        out = np.empty((problem.n_arms, 6))
        for i, own in enumerate(problem.own_wrenches):
            out[i] = own + wrench_shift(pts[i] - problem.point) @ shares[i]
        return Allocation(wrenches=out)
