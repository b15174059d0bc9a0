"""Constraints of the whole-body QP (see ``docs/qp.md`` for the equations with units).

Each function adds one named block to a :class:`~coop_qp.qp.builder.ProblemBuilder`.
Rows are scaled so that 1 is a meaningful amount: torques by their limits, internal
wrenches by their bounds, the object's Newton-Euler rows by its weight ``m g``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from coop_qp.arms.robot import JointLimits
from coop_qp.models.rigid_object import GRAVITY
from coop_qp.qp.builder import ProblemBuilder
from coop_qp.qp.cooperative.layout import Layout
from coop_qp.qp.cooperative.model import TickModel
from coop_qp.qp.problem import INF, Priority
from coop_qp.spatial import twist_shift, wrench_shift

G0 = float(np.linalg.norm(GRAVITY))  # [m/s^2]


# -- torques ------------------------------------------------------------------------------


class TorqueMap(NamedTuple):
    """The commanded torques of all arms as an affine map of the variables,
    ``tau = T x + t0`` [N m], and the stacked limits ``taubar`` [N m]."""

    T: np.ndarray
    t0: np.ndarray
    limit: np.ndarray


def torque_map(layout: Layout, tick: TickModel) -> TorqueMap:
    """The commanded torques of all arms, ``tau = T x + t0`` [N m].

    Eliminated: ``tau_i = A_i qdd_i + J_i^T F_i + b_i + g_i + c_i`` (arm dynamics with the
    reaction ``-F_i`` of the object on the hand, ``c_i`` the passive compensation).
    Explicit: ``tau_i = diag(taubar_i) u_i``.
    """
    T = np.zeros((layout.n_joints, layout.n))
    t0 = np.zeros(layout.n_joints)
    k = 0
    for i, arm in enumerate(tick.arms):
        rows = slice(k, k + arm.n)
        if layout.explicit:
            T[rows, layout.u[i]] = np.diag(arm.torque_limit)
        else:
            T[rows, layout.qdd[i]] = arm.terms.A
            T[rows, layout.F[i]] = arm.terms.J.T
            t0[rows] = arm.bias
        k += arm.n
    return TorqueMap(T, t0, torque_limits(tick))


def torque_limits(tick: TickModel) -> np.ndarray:
    """All arms' torque limits, stacked [N m]."""
    return np.concatenate([a.torque_limit for a in tick.arms])


def add_arm_dynamics(b: ProblemBuilder, layout: Layout, tick: TickModel) -> None:
    """Explicit formulation: ``A_i qdd_i + J_i^T F_i - diag(taubar_i) u_i = -(b_i + g_i + c_i)``,
    rows divided by ``taubar_i`` (hard)."""
    if not layout.explicit:
        return
    rows = []
    rhs = []
    for i, arm in enumerate(tick.arms):
        s = 1.0 / arm.torque_limit
        M = np.zeros((arm.n, layout.n))
        M[:, layout.qdd[i]] = s[:, None] * arm.terms.A
        M[:, layout.F[i]] = s[:, None] * arm.terms.J.T
        M[:, layout.u[i]] = -np.eye(arm.n)
        rows.append(M)
        rhs.append(-s * arm.bias)
    b.add_equality("arm_dynamics", np.vstack(rows), np.concatenate(rhs))


def add_torque_limits(b: ProblemBuilder, layout: Layout, torques: TorqueMap) -> None:
    """``|tau_ij| <= taubar_ij`` on the commanded torques (hard, never relaxed).

    Eliminated: rows ``tau / taubar`` in ``[-1, 1]``; explicit: the box ``|u| <= 1``.
    The minimax variant bounds ``t <= 1`` instead (its rows imply these).
    """
    if layout.explicit:
        for sl in layout.u:
            b.set_bounds(sl, -1.0, 1.0)
        return
    T, t0, limit = torques
    s = 1.0 / limit
    b.add_inequality("torque_limits", s[:, None] * T, -1.0 - s * t0, 1.0 - s * t0)


def add_peak_ratio(b: ProblemBuilder, layout: Layout, torques: TorqueMap) -> None:
    """Minimax: ``-t <= tau_ij / taubar_ij <= t`` for every joint, ``0 <= t <= 1`` (hard)."""
    assert layout.t is not None
    T, t0, limit = torques
    s = 1.0 / limit
    R = s[:, None] * T
    ones = np.zeros((layout.n_joints, layout.n))
    ones[:, layout.t] = 1.0
    b.add_inequality("peak_upper", R - ones, np.full(layout.n_joints, -INF), -s * t0)
    b.add_inequality("peak_lower", R + ones, -s * t0, np.full(layout.n_joints, INF))
    b.set_bounds(layout.t, 0.0, 1.0)


# -- kinematics and the object ---------------------------------------------------------------


def add_rigid_grasps(b: ProblemBuilder, layout: Layout, tick: TickModel) -> None:
    """``J_i qdd_i + Jdot_i qd_i = X(r_i) a + [w x (w x r_i); 0]`` for every arm (hard):
    hand i accelerates as the object point it holds [m/s^2; rad/s^2]."""
    obj = tick.object
    rows, rhs = [], []
    for i, arm in enumerate(tick.arms):
        M = np.zeros((6, layout.n))
        M[:, layout.qdd[i]] = arm.terms.J
        M[:, layout.a] = -twist_shift(obj.lever_arms[i])
        rows.append(M)
        rhs.append(obj.grasp_acceleration_bias(i) - arm.terms.Jdot_qd)
    b.add_equality("rigid_grasps", np.vstack(rows), np.concatenate(rhs))


def add_object_dynamics(b: ProblemBuilder, layout: Layout, tick: TickModel) -> None:
    """Newton-Euler of the believed object at O: ``Lambda a + mu + p = sum_i W_i F_i``,
    ``W_i = [[I, 0], [[r_i x], I]]`` (hard); rows divided by ``m g``."""
    obj = tick.object
    s = 1.0 / (obj.mass * G0)
    M = np.zeros((6, layout.n))
    M[:, layout.a] = s * obj.terms.Lambda
    for i in range(tick.n_arms):
        M[:, layout.F[i]] = -s * wrench_shift(obj.lever_arms[i])
    b.add_equality("object_dynamics", M, -s * (obj.terms.mu + obj.terms.p))


def add_tracking_equality(
    b: ProblemBuilder, layout: Layout, tick: TickModel, priority: Priority = Priority.TRACKING
) -> None:
    """Minimax variant: ``a = F*`` [m/s^2; rad/s^2], relaxable (tracking gives way first)."""
    M = np.zeros((6, layout.n))
    M[:, layout.a] = np.eye(6)
    b.add_equality("tracking", M, tick.object.desired_acceleration, priority)


# -- internal wrench -------------------------------------------------------------------------


def internal_scales(n_arms: int, force: float, moment: float) -> np.ndarray:
    """(6N,) per-component bounds of the internal wrench: force [N], moment [N m]."""
    return np.tile(np.r_[np.full(3, force), np.full(3, moment)], n_arms)


def add_internal_wrench_bounds(
    b: ProblemBuilder,
    layout: Layout,
    tick: TickModel,
    force: float,
    moment: float,
    offset: np.ndarray | None = None,
) -> None:
    """``|(P (F + d))_k| <= bound_k`` per grasp and world axis: internal force within ``force``
    [N], internal moment within ``moment`` [N m] (priority ``INTERNAL_WRENCH``).

    ``d`` (6N,) is the measured offset of the grasp wrenches from the plan (the QP
    controller's outer loop), so that the bound holds on what is measured; None: 0."""
    R = tick.object.internal / internal_scales(tick.n_arms, force, moment)[:, None]
    keep = tick.object.internal_rows
    M = np.zeros((keep.size, layout.n))
    M[:, layout.wrenches] = R[keep]
    ones = np.ones(keep.size)
    c = np.zeros(keep.size) if offset is None else R[keep] @ offset
    b.add_inequality("internal_wrench", M, -ones - c, ones - c, Priority.INTERNAL_WRENCH)


def squeeze_wrenches(grasp_points: np.ndarray, squeeze: float) -> np.ndarray:
    """Stacked (6N,) wrenches pushing every grasp towards the grasp centroid with ``squeeze``
    [N] and no moment: the raw desired internal force (projected by ``P`` before use)."""
    pts = np.asarray(grasp_points, dtype=float)
    inward = pts.mean(axis=0)[None, :] - pts
    inward /= np.maximum(np.linalg.norm(inward, axis=1, keepdims=True), 1e-12)
    F = np.zeros((len(pts), 6))
    F[:, :3] = squeeze * inward
    return F.reshape(-1)


def add_squeeze(
    b: ProblemBuilder,
    layout: Layout,
    tick: TickModel,
    squeeze: float,
    force: float,
    moment: float,
) -> None:
    """``P F = P F_sq``: the internal wrench equals a squeeze of ``squeeze`` [N] towards the
    centroid (priority ``SQUEEZE``). ``P`` has rank 6(N-1): the rows are its range's
    orthonormal basis applied to the bound-scaled projector, so they are independent."""
    Ps = tick.object.internal / internal_scales(tick.n_arms, force, moment)[:, None]
    U, sv, _ = np.linalg.svd(Ps)
    rank = 6 * (tick.n_arms - 1)
    Q = U[:, :rank]
    M = np.zeros((rank, layout.n))
    M[:, layout.wrenches] = Q.T @ Ps
    target = Q.T @ (Ps @ squeeze_wrenches(tick.object.grasp_points, squeeze))
    b.add_equality("squeeze", M, target, Priority.SQUEEZE)


# -- joint limits ----------------------------------------------------------------------------


def joint_limit_accelerations(
    q: np.ndarray, qd: np.ndarray, limits: JointLimits, horizon: float
) -> tuple[np.ndarray, np.ndarray]:
    """Acceleration bounds [rad/s^2] that keep, over ``horizon`` [s] at constant
    acceleration, the velocity within ``+-v_max`` and the position within its range:

    ``(-v_max - qd) / h <= qdd <= (v_max - qd) / h`` and
    ``2 (q_min - q - qd h) / h^2 <= qdd <= 2 (q_max - q - qd h) / h^2``.
    """
    h = horizon
    lo = np.maximum((-limits.velocity - qd) / h, 2.0 * (limits.position_lower - q - qd * h) / h**2)
    hi = np.minimum((limits.velocity - qd) / h, 2.0 * (limits.position_upper - q - qd * h) / h**2)
    return lo, hi


def add_joint_limits(
    b: ProblemBuilder, layout: Layout, tick: TickModel, horizon: float, scale: float = 10.0
) -> None:
    """Joint position and velocity limits as acceleration bounds (priority ``JOINT_LIMITS``);
    rows divided by ``scale`` [rad/s^2]."""
    rows, lo, hi = [], [], []
    for i, arm in enumerate(tick.arms):
        lower, upper = joint_limit_accelerations(arm.q, arm.qd, arm.limits, horizon)
        M = np.zeros((arm.n, layout.n))
        M[:, layout.qdd[i]] = np.eye(arm.n) / scale
        rows.append(M)
        lo.append(lower / scale)
        hi.append(upper / scale)
    b.add_inequality(
        "joint_limits",
        np.vstack(rows),
        np.concatenate(lo),
        np.concatenate(hi),
        Priority.JOINT_LIMITS,
    )
