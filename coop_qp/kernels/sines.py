"""The sum-of-sines reference motion (:class:`coop_qp.models.trajectory.SumOfSines`), compiled.

The same equations as ``SumOfSines`` (coordinates ``p = w(t) sum_k a_k sin(2 pi f_k t)``
faded in by a minimum-jerk ``w``, ``omega = J_l(theta) theta_dot``, ``omega_dot`` its
central difference with a 1e-6 s step) in one call instead of ~40 numpy calls on 6x2
arrays. The left Jacobian is written out (``J_l = I + a [theta]x + b [theta]x^2``, Taylor
series below 1e-4 rad) instead of Pinocchio's ``Jexp3``; the tests compare the reference
with the numpy one (poses and twists to 1e-14, accelerations to 1e-9: the central
difference divides the last bits of ``omega`` by 2e-6).
"""

from __future__ import annotations

import numpy as np

from coop_qp.kernels import jit

TAYLOR_BELOW = 1e-4  # [rad] below this |theta| the Jacobian's coefficients are series


@jit
def _min_jerk(s: float) -> tuple[float, float, float]:
    if s <= 0.0:
        return 0.0, 0.0, 0.0
    if s >= 1.0:
        return 1.0, 0.0, 0.0
    return (
        s**3 * (10 - 15 * s + 6 * s * s),
        30 * s * s * (1 - s) ** 2,
        60 * s * (1 - s) * (1 - 2 * s),
    )


@jit
def _coords(amplitudes: np.ndarray, w: np.ndarray, ramp: float, t: float, out: np.ndarray) -> None:
    """``out`` (3, 6) <- the coordinates, their rates and accelerations at ``t``."""
    K = amplitudes.shape[1]
    for i in range(6):
        s = 0.0
        ds = 0.0
        dds = 0.0
        for k in range(K):
            wk = w[i, k]
            aw = amplitudes[i, k] * wk
            sn = np.sin(wk * t)
            s += amplitudes[i, k] * sn
            ds += aw * np.cos(wk * t)
            dds += aw * wk * sn
        out[0, i], out[1, i], out[2, i] = s, ds, -dds
    if ramp > 0:
        x, dx, ddx = _min_jerk(t / ramp)
        dx, ddx = dx / ramp, ddx / ramp**2
        for i in range(6):
            s, ds, dds = out[0, i], out[1, i], out[2, i]
            out[0, i], out[1, i], out[2, i] = (
                x * s,
                dx * s + x * ds,
                ddx * s + 2 * dx * ds + x * dds,
            )


@jit
def _omega(theta: np.ndarray, rate: np.ndarray, out: np.ndarray) -> None:
    """``out`` (3,) <- ``J_l(theta) rate``, ``J_l = I + a [theta]x + b [theta]x^2``."""
    n2 = theta[0] * theta[0] + theta[1] * theta[1] + theta[2] * theta[2]
    n = np.sqrt(n2)
    if n < TAYLOR_BELOW:
        a = 0.5 - n2 / 24.0 + n2 * n2 / 720.0
        b = 1.0 / 6.0 - n2 / 120.0 + n2 * n2 / 5040.0
    else:
        a = (1.0 - np.cos(n)) / n2
        b = (n - np.sin(n)) / (n2 * n)
    c0 = theta[1] * rate[2] - theta[2] * rate[1]
    c1 = theta[2] * rate[0] - theta[0] * rate[2]
    c2 = theta[0] * rate[1] - theta[1] * rate[0]
    d0 = theta[1] * c2 - theta[2] * c1
    d1 = theta[2] * c0 - theta[0] * c2
    d2 = theta[0] * c1 - theta[1] * c0
    out[0] = rate[0] + a * c0 + b * d0
    out[1] = rate[1] + a * c1 + b * d1
    out[2] = rate[2] + a * c2 + b * d2


@jit
def sines_reference(
    amplitudes: np.ndarray, w: np.ndarray, ramp: float, t: float, h: float, out: np.ndarray
) -> None:
    """``out`` (3, 6) <- ``[p; theta]``, the twist ``[p_dot; omega]`` and the acceleration
    ``[p_ddot; omega_dot]`` at ``t`` (``w``: angular frequencies 2 pi f [rad/s])."""
    now = np.empty((3, 6))
    ahead = np.empty((3, 6))
    behind = np.empty((3, 6))
    _coords(amplitudes, w, ramp, t, now)
    _coords(amplitudes, w, ramp, t + h, ahead)
    _coords(amplitudes, w, ramp, t - h, behind)
    omega = np.empty(3)
    w_ahead = np.empty(3)
    w_behind = np.empty(3)
    _omega(now[0, 3:6], now[1, 3:6], omega)
    _omega(ahead[0, 3:6], ahead[1, 3:6], w_ahead)
    _omega(behind[0, 3:6], behind[1, 3:6], w_behind)
    for i in range(6):
        out[0, i] = now[0, i]
    for i in range(3):
        out[1, i] = now[1, i]
        out[2, i] = now[2, i]
        out[1, 3 + i] = omega[i]
        out[2, 3 + i] = (w_ahead[i] - w_behind[i]) / (2 * h)
