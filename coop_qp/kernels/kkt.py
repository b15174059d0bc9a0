"""KKT residuals of a dense QP, compiled (the same figures as
:func:`coop_qp.qp.problem.kkt_residuals`, which calls this when :data:`~coop_qp.kernels.JIT`).

Loops instead of temporaries: on the controllers' problems (n ~ 30-100) numpy's version is
~20 small array operations, 40-100 us; this is a few microseconds. A NaN anywhere makes the
figure NaN, as numpy's ``max`` does, so no tolerance accepts it.
"""

from __future__ import annotations

import numpy as np

from coop_qp.kernels import jit


@jit
def kkt(
    H: np.ndarray,
    g: np.ndarray,
    A: np.ndarray,
    b: np.ndarray,
    C: np.ndarray,
    l: np.ndarray,  # noqa: E741
    u: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    z: np.ndarray,
    z_box: np.ndarray,
) -> tuple[float, float, float, float]:
    """(primal, dual, complementarity, scale), as documented on
    :class:`~coop_qp.qp.problem.Residuals`."""
    n = x.shape[0]
    n_eq = b.shape[0]
    n_in = l.shape[0]
    nan = False
    primal = 0.0
    comp = 0.0
    scale = 1.0
    r = H @ x + g + z_box
    Cx = C @ x
    if n_eq:
        r += A.T @ y
        Ax = A @ x
        for k in range(n_eq):
            v = abs(Ax[k] - b[k])
            nan = nan or v != v
            primal = max(primal, v)
            scale = max(scale, abs(y[k]))
    if n_in:
        r += C.T @ z
    for k in range(n_in + n):
        if k < n_in:
            v, lo, hi, m = Cx[k], l[k], u[k], z[k]
        else:
            v, lo, hi, m = x[k - n_in], lb[k - n_in], ub[k - n_in], z_box[k - n_in]
        d_lo = lo - v
        d_hi = v - hi
        nan = nan or v != v or m != m
        primal = max(primal, max(d_lo, d_hi))
        if m > 0.0:
            comp = max(comp, m * (abs(hi - v) if np.isfinite(hi) else 1.0))
        elif m < 0.0:
            comp = max(comp, -m * (abs(v - lo) if np.isfinite(lo) else 1.0))
        scale = max(scale, abs(m))
    dual = 0.0
    for k in range(n):
        nan = nan or r[k] != r[k]
        dual = max(dual, abs(r[k]))
        scale = max(scale, abs(g[k]))
    if nan:
        return np.nan, np.nan, np.nan, np.nan
    return primal, dual, comp, scale
