"""Cost terms of the whole-body QP (weights and their units in :class:`CostWeights`).

``cost = |a - F*|^2_Wt + w_e sum_ij (tau_ij / taubar_ij)^2
         + w_p sum_i |N_i (qdd_i - qdd_i*)|^2 + eps |x|^2  (+ w_t t in the minimax variant)``

with ``F*`` the object's desired acceleration (SE(3) PD + feed-forward), ``N_i`` the
orthogonal projector on the null space of arm i's hand Jacobian and
``qdd_i* = k_p (q_i0 - q_i) - k_d qd_i`` the posture acceleration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coop_qp.qp.builder import ProblemBuilder
from coop_qp.qp.cooperative.constraints import TorqueMap
from coop_qp.qp.cooperative.layout import Layout
from coop_qp.qp.cooperative.model import TickModel


@dataclass(frozen=True)
class CostWeights:
    """Weights of the QP cost (the cost is dimensionless).

    Attributes:
        tracking: (6,) weight of ``(a - F*)^2`` [s^4/m^2] x3 then [s^4/rad^2] x3.
        effort: weight of ``sum (tau/taubar)^2`` [-].
        posture: weight of the null-space posture error ``|N (qdd - qdd*)|^2`` [s^4/rad^2].
        posture_kp: posture stiffness [1/s^2]; posture_kd: posture damping [1/s].
        regularization: weight of ``|qdd|^2`` [s^4/rad^2], ``|F / (m g)|^2`` [-], ``|a|^2``
            [s^4/m^2] and ``|t|^2`` [-]: keeps the Hessian positive definite.
        peak: minimax variant, weight of the linear cost on ``t`` [-]; it must dominate
            the effort term (which then only breaks ties), else the sum of squares trades
            against the peak: on the heavy task weight 1 leaves a peak of 0.91, 100 gives 0.78.
    """

    tracking: np.ndarray
    effort: float = 1.0
    posture: float = 1.0
    posture_kp: float = 25.0
    posture_kd: float = 10.0
    regularization: float = 1e-6
    peak: float = 100.0


def add_tracking(b: ProblemBuilder, layout: Layout, tick: TickModel, weights: np.ndarray) -> None:
    """``sum_k w_k (a_k - F*_k)^2``: the object pose cost, a soft acceleration target."""
    b.add_least_squares(layout.a, np.eye(6), tick.object.desired_acceleration, weights)


def add_effort(b: ProblemBuilder, torques: TorqueMap, weight: float) -> None:
    """``w sum_ij (tau_ij / taubar_ij)^2`` on the commanded torques (gravity, inertia and
    compensation included)."""
    if weight <= 0:
        return
    T, t0, limit = torques
    s = 1.0 / limit
    b.add_least_squares_full(s[:, None] * T, -s * t0, weight)


def null_projector(J: np.ndarray, damping: float = 1e-9) -> np.ndarray:
    """``I - J^T (J J^T)^-1 J`` (n, n): orthogonal projector on the null space of a full
    row-rank ``J`` (6, n); ``damping`` keeps it finite at a singularity."""
    JJt = J @ J.T + damping * np.eye(J.shape[0])
    return np.eye(J.shape[1]) - J.T @ np.linalg.solve(JJt, J)


def add_posture(
    b: ProblemBuilder, layout: Layout, tick: TickModel, weight: float, kp: float, kd: float
) -> None:
    """``w |N_i (qdd_i - qdd_i*)|^2`` per arm: hold the initial posture in the null space
    (no effect on the object; nothing at all for non-redundant arms)."""
    if weight <= 0:
        return
    for i, arm in enumerate(tick.arms):
        if arm.n <= 6:
            continue
        N = null_projector(arm.terms.J)
        target = kp * (arm.q_posture - arm.q) - kd * arm.qd
        b.add_least_squares(layout.qdd[i], N, N @ target, weight)


def add_regularization(b: ProblemBuilder, layout: Layout, tick: TickModel, eps: float) -> None:
    """``eps (|qdd|^2 + |F / (m g)|^2 + |a|^2 + |t|^2)``: a small, positive-definite floor."""
    if eps <= 0:
        return
    w = np.full(layout.n, eps)
    w[layout.wrenches] = eps / (tick.object.mass * 9.81) ** 2
    b.add_diagonal(slice(0, layout.n), w)


def add_peak(b: ProblemBuilder, layout: Layout, weight: float) -> None:
    """Minimax: ``w t``, the largest torque ratio."""
    assert layout.t is not None
    b.add_linear(layout.t, weight)
