"""One arm's operational-space terms at a point of its last link (Khatib 1988, eqs. 41, 44-45).

With ``A qdd + b + g = Gamma`` and ``J`` the Jacobian of the point, world-aligned axes:
``Lambda = (J A^-1 J^T)^-1``, ``Jbar = A^-1 J^T Lambda`` (the dynamically consistent inverse),
``mu = Lambda (J A^-1 b - Jdot qd)`` and ``p = Jbar^T g``.

The formulas are written once, as the blocks :func:`point_jacobian` and
:func:`effector_dynamics` (compiled with numba where it is installed,
:mod:`coop_qp.kernels.linalg`); :func:`shift_to_point` and :func:`effector_terms` are their
readable API, and the controllers' compiled ticks call the same blocks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coop_qp.arms.robot import ArmTerms
from coop_qp.exceptions import SingularConfigurationError
from coop_qp.kernels import jit
from coop_qp.kernels.linalg import OK, SINGULAR, cho_solve, chol, cross, mm, mv, skew, spd_inverse

MAX_CONDITION = 1e10
"""The largest condition number of ``J A^-1 J^T`` accepted (a singular configuration beyond)."""


@dataclass(frozen=True)
class EffectorTerms:
    """One arm's terms at the object operational point, world-aligned axes.

    Attributes:
        arm: the arm's joint-space terms at the point (``J``, ``Jdot_qd`` at O_o).
        Lambda: (6, 6) effector operational inertia.
        mu: (6,) Coriolis/centrifugal wrench [N; N m].
        p: (6,) gravity wrench [N; N m].
        Jbar: (n, 6) dynamically consistent generalized inverse of J.
        A_inv: (n, n) inverse joint-space inertia.
    """

    arm: ArmTerms
    Lambda: np.ndarray
    mu: np.ndarray
    p: np.ndarray
    Jbar: np.ndarray
    A_inv: np.ndarray


@jit
def point_jacobian(
    J: np.ndarray, Jdot_qd: np.ndarray, twist: np.ndarray, r: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Jacobian (6, n) and classical acceleration at qdd = 0 (6,) [m/s^2; rad/s^2] of the point
    ``p + r`` rigidly attached to a frame with Jacobian ``J``, ``Jdot_qd`` and ``twist``
    ``[v; omega]`` at ``p`` (``r`` [m], world axes): ``v' = v + omega x r``."""
    Jp = J.copy()
    Jp[0:3] = J[0:3] - mm(skew(r), J[3:6])
    w = twist[3:6]
    jd = Jdot_qd.copy()
    jd[0:3] = Jdot_qd[0:3] - cross(r, Jdot_qd[3:6]) + cross(w, cross(w, r))
    return Jp, jd


@jit
def effector_dynamics(
    A: np.ndarray,
    b: np.ndarray,
    g: np.ndarray,
    J: np.ndarray,
    Jdot_qd: np.ndarray,
    max_condition: float,
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(status, Lambda, mu, p, Jbar)`` of one arm at the point of Jacobian ``J`` (6, n)
    (eqs. 41, 44-45): ``A`` (n, n) joint inertia [kg m^2] (lower triangle read), ``b`` (n,)
    Coriolis and centrifugal, ``g`` (n,) gravity torques [N m], ``Jdot_qd`` (6,).

    ``A`` is factored (Cholesky) and solved against, never inverted. ``status`` is
    :data:`~coop_qp.kernels.linalg.SINGULAR` (the rest zeros) if ``A`` or ``J A^-1 J^T`` is
    not positive definite or the latter's condition number exceeds ``max_condition``.
    """
    n = A.shape[0]
    Lambda = np.zeros((6, 6))
    Jbar = np.zeros((n, 6))
    mu = np.zeros(6)
    p = np.zeros(6)
    L = np.zeros((n, n))
    if not chol(A, n, L):
        return SINGULAR, Lambda, mu, p, Jbar
    X = J.T.copy()  # A^-1 J^T (n, 6)
    cho_solve(L, n, X)
    Lambda_inv = mm(J, X)
    Lambda_inv = 0.5 * (Lambda_inv + Lambda_inv.T)
    L6 = np.zeros((6, 6))
    if not spd_inverse(Lambda_inv, 6, L6, max_condition, Lambda):
        return SINGULAR, Lambda, mu, p, Jbar
    Jbar[:, :] = mm(X, Lambda)
    y = np.zeros((n, 1))
    y[:, 0] = b
    cho_solve(L, n, y)
    mu[:] = mv(Lambda, mv(J, y[:, 0]) - Jdot_qd)
    p[:] = mv(Jbar.T, g)
    return OK, Lambda, mu, p, Jbar


def shift_to_point(terms: ArmTerms, r: np.ndarray) -> ArmTerms:
    """Terms of the point ``p + r`` rigidly attached to the frame (r in world axes [m])."""
    r = np.asarray(r, dtype=float)
    J, Jdot_qd = point_jacobian(terms.J, terms.Jdot_qd, terms.twist, r)
    twist = terms.twist.copy()
    twist[:3] = terms.twist[:3] + cross(terms.twist[3:], r)
    pose = terms.pose.copy()
    pose.translation = pose.translation + r
    return ArmTerms(
        A=terms.A,
        b=terms.b,
        g=terms.g,
        J=J,
        Jdot_qd=Jdot_qd,
        pose=pose,
        twist=twist,
        A_inv=terms.A_inv,
    )


def effector_terms(
    arm: ArmTerms, robot_name: str = "", A_inv: np.ndarray | None = None
) -> EffectorTerms:
    """Operational-space terms of one arm (eqs. 41, 44-45) by :func:`effector_dynamics`;
    ``A_inv`` (kept in the result) may be given (e.g. from Pinocchio's ``computeMinverse``),
    else it is ``arm.A_inv`` or computed from ``arm.A``.

    Raises:
        SingularConfigurationError: ``A`` or ``J A^-1 J^T`` is singular or too badly
            conditioned (condition number above :data:`MAX_CONDITION`).
    """
    A = np.ascontiguousarray(arm.A, dtype=float)
    status, Lambda, mu, p, Jbar = effector_dynamics(
        A,
        np.ascontiguousarray(arm.b, dtype=float),
        np.ascontiguousarray(arm.g, dtype=float),
        np.ascontiguousarray(arm.J, dtype=float),
        np.ascontiguousarray(arm.Jdot_qd, dtype=float),
        MAX_CONDITION,
    )
    if status != OK:
        raise SingularConfigurationError(
            "J A^-1 J^T at the object point", _condition(A, arm.J), robot_name
        )
    if A_inv is None:
        A_inv = arm.A_inv if arm.A_inv is not None else np.linalg.inv(A)
    return EffectorTerms(arm=arm, Lambda=Lambda, mu=mu, p=p, Jbar=Jbar, A_inv=A_inv)


def _condition(A: np.ndarray, J: np.ndarray) -> float:
    """The condition number of ``J A^-1 J^T`` (inf if ``A`` is singular), for the error."""
    try:
        Lambda_inv = J @ np.linalg.solve(A, J.T)
    except np.linalg.LinAlgError:
        return float(np.inf)
    cond = float(np.linalg.cond(Lambda_inv))
    return cond if np.isfinite(cond) else float(np.inf)
