"""One arm's operational-space terms at a point of its last link (Khatib 1988, eqs. 41, 44-45).

With ``A qdd + b + g = Gamma`` and ``J`` the Jacobian of the point, world-aligned axes:
``Lambda = (J A^-1 J^T)^-1``, ``Jbar = A^-1 J^T Lambda`` (the dynamically consistent inverse),
``mu = Lambda (J A^-1 b - Jdot qd)`` and ``p = Jbar^T g``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack

from coop_qp.arms.robot import ArmTerms
from coop_qp.exceptions import SingularConfigurationError
from coop_qp.spatial import cross, twist_shift

MAX_CONDITION = 1e10
_EYE6 = np.eye(6)
_potrf, _potrs = lapack.dpotrf, lapack.dpotrs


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


def shift_to_point(terms: ArmTerms, r: np.ndarray) -> ArmTerms:
    """Terms of the point ``p + r`` rigidly attached to the frame (r in world axes [m])."""
    X = twist_shift(r)
    w = terms.twist[3:]
    Jdot_qd = X @ terms.Jdot_qd
    Jdot_qd[:3] += cross(w, cross(w, r))
    pose = terms.pose.copy()
    pose.translation = pose.translation + r
    return ArmTerms(
        A=terms.A,
        b=terms.b,
        g=terms.g,
        J=X @ terms.J,
        Jdot_qd=Jdot_qd,
        pose=pose,
        twist=X @ terms.twist,
        A_inv=terms.A_inv,
    )


def effector_terms(
    arm: ArmTerms, robot_name: str = "", A_inv: np.ndarray | None = None
) -> EffectorTerms:
    """Operational-space terms of one arm (eqs. 41, 44-45); ``A_inv`` may be given
    (e.g. from Pinocchio's ``computeMinverse``), else it is computed from ``arm.A``."""
    if A_inv is None:
        A_inv = arm.A_inv
    if A_inv is None:
        try:
            L_inv = np.linalg.inv(np.linalg.cholesky(arm.A))
        except np.linalg.LinAlgError as exc:
            raise SingularConfigurationError("joint-space inertia", np.inf, robot_name) from exc
        A_inv = L_inv.T @ L_inv
    Lambda_inv = arm.J @ A_inv @ arm.J.T
    # Cholesky of J A^-1 J^T (LAPACK directly: numpy's wrappers cost ~8x more at 6x6). It
    # fails if the matrix is not positive definite; the spread of its pivots bounds the
    # condition number from below and costs nothing more.
    chol, info = _potrf(Lambda_inv, lower=1)
    if info != 0:
        raise SingularConfigurationError("J A^-1 J^T at the object point", np.inf, robot_name)
    pivots = np.diagonal(chol)
    cond = float((pivots.max() / pivots.min()) ** 2)
    if not np.isfinite(cond) or cond > MAX_CONDITION:
        raise SingularConfigurationError("J A^-1 J^T at the object point", cond, robot_name)
    Lambda, _ = _potrs(chol, _EYE6, lower=1)
    Lambda = 0.5 * (Lambda + Lambda.T)
    Jbar = A_inv @ arm.J.T @ Lambda
    mu = Lambda @ (arm.J @ (A_inv @ arm.b) - arm.Jdot_qd)
    p = Jbar.T @ arm.g
    return EffectorTerms(arm=arm, Lambda=Lambda, mu=mu, p=p, Jbar=Jbar, A_inv=A_inv)
