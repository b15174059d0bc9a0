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
The split is the block :func:`pinv_split`.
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
from coop_qp.kernels.linalg import OK, SINGULAR, cho_solve, chol, cross, mm, mv


@jit
def pinv_shares(
    load_wrench: np.ndarray, grasp_points: np.ndarray, length_unit: float
) -> tuple[bool, np.ndarray]:
    """``(ok, F_c)``: ``F_c = W^+ F_l`` (N, 6) in the unit of length ``length_unit`` [m], per
    grasp the wrench [N; N m] about its grasp point (``load_wrench`` (6,) about the grasp
    centroid, ``grasp_points`` (N, 3) [m], world axes); ``ok`` False if ``W W^T`` is
    singular."""
    N = grasp_points.shape[0]
    c = np.zeros(3)
    for i in range(N):
        c += grasp_points[i]
    c /= N
    F_l = load_wrench.copy()
    F_l[3:6] /= length_unit  # in the unit L: positions r / L, moments n / L; W keeps its form
    W = np.zeros((6, 6 * N))
    for i in range(N):
        rho = grasp_points[i] / length_unit - c / length_unit
        for a in range(6):
            W[a, 6 * i + a] = 1.0
        W[3, 6 * i + 1], W[3, 6 * i + 2] = -rho[2], rho[1]
        W[4, 6 * i + 0], W[4, 6 * i + 2] = rho[2], -rho[0]
        W[5, 6 * i + 0], W[5, 6 * i + 1] = -rho[1], rho[0]
    L = np.zeros((6, 6))
    F_c = np.zeros((N, 6))
    if not chol(mm(W, W.T), 6, L):
        return False, F_c
    y = np.zeros((6, 1))
    y[:, 0] = F_l
    cho_solve(L, 6, y)
    flat = mv(W.T, y[:, 0])
    for i in range(N):
        F_c[i, 0:3] = flat[6 * i : 6 * i + 3]
        F_c[i, 3:6] = flat[6 * i + 3 : 6 * i + 6] * length_unit
    return True, F_c


@jit
def pinv_split(problem: tuple, options: np.ndarray, wrenches: np.ndarray, alpha: np.ndarray) -> int:
    """``F_oi = own_i + W(p_i - O) (W^+ F_l)_i`` with ``options = [length_unit]`` [m]
    (:data:`~coop_qp.allocators.allocator.SplitBlock`)."""
    problem = SplitInput(*problem)
    pts, O = problem.points, problem.point
    N = pts.shape[0]
    c = np.zeros(3)
    for i in range(N):
        c += pts[i]
    c /= N
    F_l = problem.load.copy()  # about O -> about the centroid (moment arm O - centroid)
    F_l[3:6] += cross(O - c, problem.load[0:3])
    ok, F_c = pinv_shares(F_l, pts, options[0])
    if not ok:
        return SINGULAR
    for i in range(N):
        f = F_c[i, 0:3]
        wrenches[i, 0:3] = problem.own[i, 0:3] + f
        wrenches[i, 3:6] = problem.own[i, 3:6] + F_c[i, 3:6] + cross(pts[i] - O, f)
    return OK


def _check_length_unit(length_unit: float) -> None:
    if not np.isfinite(length_unit) or length_unit <= 0:
        raise ValueError(f"length_unit must be a positive length [m], got {length_unit!r}.")


def pinv_grasp_wrenches(
    load_wrench: np.ndarray, grasp_points: np.ndarray, length_unit: float = 1.0
) -> np.ndarray:
    """``F_c = W^+ F_l`` (N, 6) in the unit of length ``length_unit`` [m] (:func:`pinv_shares`).

    Args:
        load_wrench: (6,) the wrench on the object [N; N m] about the grasp centroid.
        grasp_points: (N, 3) grasp points [m], world.
        length_unit: ``L`` [m] (module docstring), positive.

    Returns:
        Per grasp, the wrench [N; N m] about its grasp point, world axes.
    """
    _check_length_unit(length_unit)
    ok, F_c = pinv_shares(
        np.asarray(load_wrench, dtype=float),
        np.ascontiguousarray(grasp_points, dtype=float),
        float(length_unit),
    )
    if not ok:
        raise ValueError(f"W W^T is singular for the grasp points {grasp_points!r}.")
    return F_c


class PinvAllocator(Allocator):
    """Own dynamics plus the Moore-Penrose share of the load (least squared grasp wrenches).

    Args:
        length_unit: the unit of length ``L`` [m] of the squared-wrench cost (module
            docstring); 1 m is the plain Moore-Penrose inverse in SI units.
    """

    name = "pinv"

    def __init__(self, length_unit: float = 1.0) -> None:
        _check_length_unit(length_unit)
        self.length_unit = float(length_unit)

    def compiled_split(self) -> CompiledSplit:
        return CompiledSplit(pinv_split, np.array([self.length_unit]))

    def allocate(self, problem: AllocationProblem) -> Allocation:
        status, allocation = run_split(self.compiled_split(), problem)
        if status != OK:
            raise ValueError(f"W W^T is singular for the grasp points {problem.grasp_points!r}.")
        return allocation
