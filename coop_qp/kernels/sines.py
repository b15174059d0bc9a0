"""The minimum-jerk profile, and the coordinates of the sum-of-sines reference motion
(:meth:`coop_qp.models.trajectory.SumOfSines._coords_at`), compiled.

``p(t) = w(t) sum_k a_k sin(2 pi f_k t)`` faded in by a minimum-jerk ``w``, with its first
and second derivatives, at a few times: one call instead of ~30 numpy calls on (3, 6, K)
arrays. Bit for bit the numpy version (tested): the same products in the same order, the
same ``sin``/``cos``/``pow`` (libm, as numpy's), and numpy's order of summation over the
sines (sequential, as numpy's reduction of a short contiguous axis is), for up to
:data:`MAX_SINES` sines per coordinate.
"""

from __future__ import annotations

import numpy as np

from coop_qp.kernels import jit

MAX_SINES = 8  # beyond this numpy's pairwise summation may regroup the terms


def min_jerk(s: float, two: float = 2.0, three: float = 3.0) -> tuple[float, float, float]:
    """``(x, dx/ds, d2x/ds2)`` of ``x = 10 s^3 - 15 s^4 + 6 s^5`` on [0, 1], clamped outside.

    The exponents are arguments so that the compiled code calls libm's ``pow`` at run time,
    as Python's float power does: with constants LLVM turns ``y ** 2.0`` into ``y * y``,
    which differs from ``pow`` in the last bit for about 1 value in 2000."""
    if s <= 0.0:
        return 0.0, 0.0, 0.0
    if s >= 1.0:
        return 1.0, 0.0, 0.0
    x = s**three * (10 - 15 * s + 6 * s * s)
    dx = 30 * s * s * (1 - s) ** two
    ddx = 60 * s * (1 - s) * (1 - 2 * s)
    return x, dx, ddx


_min_jerk = jit(min_jerk)  # the compiled one, for the kernel below (Python calls min_jerk)


@jit
def sines_coords(
    amplitudes: np.ndarray,
    w: np.ndarray,
    aw: np.ndarray,
    aww: np.ndarray,
    ramp: float,
    times: np.ndarray,
    s: np.ndarray,
    ds: np.ndarray,
    dds: np.ndarray,
    two: float = 2.0,
    three: float = 3.0,
) -> None:
    """``s, ds, dds`` (T, 6) <- the coordinates and their derivatives at ``times`` (T,);
    ``w = 2 pi f``, ``aw = a w``, ``aww = a w w`` (6, K), as ``SumOfSines`` forms them
    (``two``, ``three``: :func:`min_jerk`'s exponents, run-time values)."""
    K = amplitudes.shape[1]
    for it in range(times.shape[0]):
        t = times[it]
        for i in range(6):
            wt = w[i, 0] * t
            sn = np.sin(wt)
            s0 = amplitudes[i, 0] * sn
            d0 = aw[i, 0] * np.cos(wt)
            dd0 = aww[i, 0] * sn
            for k in range(1, K):
                wt = w[i, k] * t
                sn = np.sin(wt)
                s0 += amplitudes[i, k] * sn
                d0 += aw[i, k] * np.cos(wt)
                dd0 += aww[i, k] * sn
            s[it, i] = s0
            ds[it, i] = d0
            dds[it, i] = -dd0
    if ramp > 0 and np.min(times) < ramp:  # after the fade-in numpy skips these products
        for it in range(times.shape[0]):
            x, dx, ddx = _min_jerk(times[it] / ramp, two, three)
            dx, ddx = dx / ramp, ddx / ramp**two
            for i in range(6):
                a, b, c = s[it, i], ds[it, i], dds[it, i]
                s[it, i] = x * a
                ds[it, i] = dx * a + x * b
                dds[it, i] = ddx * a + 2 * dx * b + x * c
