"""Small dense linear algebra for the compiled kernels, as loops.

On the 3-, 6- and 7-sized arrays of a control tick numba's ``@`` and ``np.linalg`` call
BLAS/LAPACK through wrappers that copy and allocate: a microsecond each, more than the
arithmetic. These loops are what the kernels use instead.
"""

from __future__ import annotations

import numpy as np

from coop_qp.kernels import jit


@jit
def chol(A: np.ndarray, n: int, L: np.ndarray) -> bool:
    """Lower Cholesky factor of ``A[:n, :n]`` into ``L[:n, :n]``; False if not positive."""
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


@jit
def cho_solve(L: np.ndarray, n: int, B: np.ndarray) -> None:
    """``B[:n] <- (L L^T)^-1 B[:n]`` in place, ``B`` (n, k)."""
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


@jit
def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.empty(3)
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]
    return out


@jit
def mv(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``A x`` as a loop (numba's ``@`` calls BLAS: slower on 3- and 6-vectors)."""
    r, c = A.shape
    out = np.zeros(r)
    for i in range(r):
        s = 0.0
        for j in range(c):
            s += A[i, j] * x[j]
        out[i] = s
    return out


@jit
def mm(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A B`` as a loop (small matrices)."""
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


@jit
def cross_into(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """``out <- a x b`` (3-vectors)."""
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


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
    for a in range(n):
        for c in range(n):
            out[a, c] = 0.5 * (Y[a, c] + Y[c, a])
    return True
