"""Khatib's augmented object: the object and the arms' effectors as one body.

At the object operational point O_o (Khatib 1988, sections 3-5, in velocity form with
world-aligned axes, see NOTES.md), arm i with ``A_i qdd + b_i + g_i = Gamma_i`` and
Jacobian ``J_i`` of O_o seen as a point of its last link has

* ``Lambda_i = (J_i A_i^-1 J_i^T)^-1`` (eq. 41; equals ``J_i^-T A_i J_i^-1``, eq. 2, for n_i = 6),
* ``Jbar_i = A_i^-1 J_i^T Lambda_i`` (dynamically consistent inverse),
* ``mu_i = Lambda_i (J_i A_i^-1 b_i - Jdot_i qd_i)``, ``p_i = Jbar_i^T g_i`` (eqs. 44-45),

and (Lemma 2, eq. 21) ``Lambda_s = Lambda_l + sum Lambda_i``, ``mu_s = mu_l + sum mu_i``,
``p_s = p_l + sum p_i``: with ``Gamma_i = J_i^T F_i`` the object moves as
``Lambda_s a + mu_s + p_s = sum F_i``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from coop_qp.arms.operational import EffectorTerms
from coop_qp.models.rigid_object import OperationalTerms


def augmented_object(
    load: OperationalTerms, effectors: Sequence[EffectorTerms]
) -> OperationalTerms:
    """Lemma 2 (Khatib 1988, eqs. 21, 24-25, 45): the augmented object's terms."""
    Lambda = load.Lambda + sum(e.Lambda for e in effectors)
    mu = load.mu + sum(e.mu for e in effectors)
    p = load.p + sum(e.p for e in effectors)
    return OperationalTerms(Lambda=Lambda, mu=mu, p=p)


def reflected_load_inverse(e: EffectorTerms, Lambda_s: np.ndarray) -> np.ndarray:
    """``Jbar_i`` with the reflected load (eqs. 52-53), (n, 6).

    ``A_plus = A + J^T (Lambda_s - Lambda_i) J``; ``Jbar = A_plus^-1 J^T (J A_plus^-1 J^T)^-1``.
    (By the Woodbury identity this equals the inverse with ``A`` alone; tested.)
    """
    J = e.arm.J
    A_plus = e.arm.A + J.T @ (Lambda_s - e.Lambda) @ J
    A_plus_inv_Jt = np.linalg.solve(A_plus, J.T)
    return A_plus_inv_Jt @ np.linalg.inv(J @ A_plus_inv_Jt)


def null_space_projector(e: EffectorTerms, Jbar: np.ndarray) -> np.ndarray:
    """``I - J^T Jbar^T`` (eq. 54), (n, n): torques through it do not move the object."""
    return np.eye(e.arm.J.shape[1]) - e.arm.J.T @ Jbar.T
