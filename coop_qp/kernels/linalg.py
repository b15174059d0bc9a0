"""The shared vocabulary of the compiled blocks: small dense linear algebra.

Every block of a control law (``object_dynamics`` in :mod:`coop_qp.models.rigid_object`,
``effector_dynamics`` in :mod:`coop_qp.arms.operational`, each allocator's split, ...) is
written with these operations and plain indexing, once. Compiled (:data:`coop_qp.kernels.JIT`),
they are loops: on the 3-, 6- and 7-sized arrays of a control tick numba's ``@`` and
``np.linalg`` call BLAS/LAPACK through wrappers that copy and allocate, a microsecond each,
more than the arithmetic. Interpreted (no numba, or ``COOP_QP_NO_JIT=1``) they are numpy's
vectorized calls, so the same blocks run at numpy speed instead of as Python loops.
"""

from __future__ import annotations

import numpy as np

from coop_qp.kernels import JIT, jit

OK, SINGULAR, EDGE_CASE, NOT_FINITE = 0, 1, 2, 3
"""Status codes of the blocks: ``OK``, or why a block computed nothing (a matrix not positive
definite or too badly conditioned, a case the readable code handles, non-finite input)."""


def _chol_loops(A: np.ndarray, n: int, L: np.ndarray) -> bool:
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return False
        d = np.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / d
        for i in range(j):
            L[i, j] = 0.0
    return True


def _chol_numpy(A: np.ndarray, n: int, L: np.ndarray) -> bool:
    lower = np.tril(A[:n, :n])
    try:
        L[:n, :n] = np.linalg.cholesky(lower + np.tril(lower, -1).T)
    except np.linalg.LinAlgError:
        return False
    return True


def _cho_solve_loops(L: np.ndarray, n: int, B: np.ndarray) -> None:
    k = B.shape[1]
    for c in range(k):
        for i in range(n):
            s = B[i, c]
            for j in range(i):
                s -= L[i, j] * B[j, c]
            B[i, c] = s / L[i, i]
        for i in range(n - 1, -1, -1):
            s = B[i, c]
            for j in range(i + 1, n):
                s -= L[j, i] * B[j, c]
            B[i, c] = s / L[i, i]


def _cho_solve_numpy(L: np.ndarray, n: int, B: np.ndarray) -> None:
    Ln = L[:n, :n]
    B[:n] = np.linalg.solve(Ln.T, np.linalg.solve(Ln, B[:n]))


def _mv_loops(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    r, c = A.shape
    out = np.zeros(r)
    for i in range(r):
        s = 0.0
        for j in range(c):
            s += A[i, j] * x[j]
        out[i] = s
    return out


def _mm_loops(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    r, k = A.shape
    c = B.shape[1]
    out = np.zeros((r, c))
    for i in range(r):
        for j in range(c):
            s = 0.0
            for h in range(k):
                s += A[i, h] * B[h, j]
            out[i, j] = s
    return out


def _mv_numpy(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    return A @ x


def _mm_numpy(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    return A @ B


chol = jit(_chol_loops) if JIT else jit(_chol_numpy)
"""``chol(A, n, L) -> bool``: lower Cholesky factor of ``A[:n, :n]`` (its lower triangle is
read) into ``L[:n, :n]``; False if ``A`` is not positive definite."""

cho_solve = jit(_cho_solve_loops) if JIT else jit(_cho_solve_numpy)
"""``cho_solve(L, n, B)``: ``B[:n] <- (L L^T)^-1 B[:n]`` in place, ``B`` (n, k)."""

mv = jit(_mv_loops) if JIT else jit(_mv_numpy)
"""``mv(A, x)``: the product ``A x`` (a new array)."""

mm = jit(_mm_loops) if JIT else jit(_mm_numpy)
"""``mm(A, B)``: the product ``A B`` (a new array)."""


@jit
def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` of two 3-vectors (a new array)."""
    out = np.empty(3)
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]
    return out


@jit
def cross_into(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """``out <- a x b`` (3-vectors)."""
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@jit
def skew(v: np.ndarray) -> np.ndarray:
    """The 3x3 matrix ``[v x]``: ``skew(v) @ w == cross(v, w)``."""
    out = np.zeros((3, 3))
    out[0, 1] = -v[2]
    out[0, 2] = v[1]
    out[1, 0] = v[2]
    out[1, 2] = -v[0]
    out[2, 0] = -v[1]
    out[2, 1] = v[0]
    return out


@jit
def spd_inverse(
    A: np.ndarray, n: int, L: np.ndarray, max_condition: float, out: np.ndarray
) -> bool:
    """``out[:n, :n] <- A[:n, :n]^-1`` (symmetrized) for a symmetric positive definite ``A``
    (its lower triangle is read), by Cholesky into the work array ``L``; False, and ``out``
    untouched, if ``A`` is not positive definite or its condition number (estimated from the
    factor's diagonal) exceeds ``max_condition``."""
    if not chol(A, n, L):
        return False
    dmax = 0.0
    dmin = np.inf
    for a in range(n):
        dmax = max(dmax, L[a, a])
        dmin = min(dmin, L[a, a])
    cond = (dmax / dmin) ** 2
    if not (np.isfinite(cond) and cond <= max_condition):
        return False
    Y = np.eye(n)
    cho_solve(L, n, Y)
    out[:n, :n] = 0.5 * (Y + Y.T)
    return True
