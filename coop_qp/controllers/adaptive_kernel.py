"""The adaptive controller's tick (torques, regressor, sliding twist), compiled.

The same equations as :meth:`coop_qp.controllers.adaptive.AdaptiveController.compute` up to
the adaptation step: :func:`~coop_qp.arms.operational.effector_terms` at each hand,
:func:`~coop_qp.controllers.adaptive.sliding_reference` (given ``log3`` and ``Jlog3`` of
``R_e``), :func:`~coop_qp.models.regressor.object_regressor`, the motion split
(:func:`~coop_qp.models.grasp.min_norm_split` or
:func:`~coop_qp.models.grasp.torque_weighted_split`), the internal-force PI with either
projector, :class:`~coop_qp.models.closed_chain.OperationalInertiaRate` (given Pinocchio's
Coriolis matrix and ``Jdot``) and the joint torques. The joint-space inertia is factored
(Cholesky) and solved against, never inverted. The adaptation itself (one matrix-vector
product and the consistent projection) stays the reference code. A nonzero status means
the reference must run this tick (singular terms, coincident grasps, non-finite state).
"""

from __future__ import annotations

import numpy as np

from coop_qp.arms.friction import passive_torques
from coop_qp.kernels import jit
from coop_qp.kernels.linalg import (
    NOT_FINITE,
    OK,
    SINGULAR,
    cho_solve,
    chol,
    cross,
    mm,
    mv,
    spd_inverse,
)
from coop_qp.models.trajectory import point_motion

EDGE_CASE = 2
MIN_NORM, TORQUE_WEIGHTED = 0, 1
PAPER, NON_SQUEEZING = 0, 1


@jit
def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


@jit
def _phi(x: np.ndarray) -> np.ndarray:
    """:func:`coop_qp.models.regressor.inertia_regressor`."""
    vx, vy, vz, wx, wy, wz = x[0], x[1], x[2], x[3], x[4], x[5]
    P = np.zeros((6, 10))
    P[0, 0], P[0, 2], P[0, 3] = vx, -wz, wy
    P[1, 0], P[1, 1], P[1, 3] = vy, wz, -wx
    P[2, 0], P[2, 1], P[2, 2] = vz, -wy, wx
    P[3, 2], P[3, 3], P[3, 4], P[3, 5], P[3, 7] = vz, -vy, wx, wy, wz
    P[4, 1], P[4, 3], P[4, 5], P[4, 6], P[4, 8] = -vz, vx, wx, wy, wz
    P[5, 1], P[5, 2], P[5, 7], P[5, 8], P[5, 9] = vy, -vx, wx, wy, wz
    return P


@jit
def _force_cross(nu: np.ndarray) -> np.ndarray:
    """:func:`coop_qp.models.regressor.force_cross`."""
    X = np.zeros((6, 6))
    W = _skew(nu[3:6])
    V = _skew(nu[0:3])
    X[0:3, 0:3] = W
    X[3:6, 0:3] = V
    X[3:6, 3:6] = W
    return X


@jit
def object_regressor(
    R: np.ndarray, r: np.ndarray, nu: np.ndarray, nu_r: np.ndarray, a_r: np.ndarray,
    gravity: np.ndarray,
) -> np.ndarray:  # fmt: skip
    """:func:`coop_qp.models.regressor.object_regressor` (6, 10)."""
    w, w_r = nu[3:6], nu_r[3:6]
    Rt = R.T.copy()
    v_ro = nu_r[0:3] + cross(w_r, r)
    nu_b = np.empty(6)
    nu_b[0:3] = mv(Rt, nu[0:3] + cross(w, r))
    nu_b[3:6] = mv(Rt, w)
    nu_rb = np.empty(6)
    nu_rb[0:3] = mv(Rt, v_ro)
    nu_rb[3:6] = mv(Rt, w_r)
    a_o = a_r[0:3] + cross(a_r[3:6], r) - cross(w, v_ro) + cross(w_r, cross(w, r))
    a_o = a_o - gravity
    a_rb = np.empty(6)
    a_rb[0:3] = mv(Rt, a_o)
    a_rb[3:6] = mv(Rt, a_r[3:6] - cross(w, w_r))
    # body_regressor: Phi(a_r + 1/2 nu x nu_r) + 1/2 (nu x* Phi(nu_r) + nu_r x* Phi(nu))
    mc = np.empty(6)
    mc[0:3] = cross(nu_b[3:6], nu_rb[0:3]) + cross(nu_b[0:3], nu_rb[3:6])
    mc[3:6] = cross(nu_b[3:6], nu_rb[3:6])
    Yb = _phi(a_rb + 0.5 * mc)
    Yb += 0.5 * (mm(_force_cross(nu_b), _phi(nu_rb)) + mm(_force_cross(nu_rb), _phi(nu_b)))
    Y = np.empty((6, 10))
    Y[0:3] = mm(R, Yb[0:3])
    Y[3:6] = mm(R, Yb[3:6]) + mm(_skew(r), Y[0:3])
    return Y


@jit
def adaptive_tick(
    dofs: np.ndarray,
    arm_M: np.ndarray,
    arm_nle: np.ndarray,
    arm_g: np.ndarray,
    arm_J: np.ndarray,
    arm_Jdot: np.ndarray,
    arm_twist: np.ndarray,
    arm_t: np.ndarray,
    arm_C: np.ndarray,
    arm_dJ: np.ndarray,
    arm_q: np.ndarray,
    arm_qd: np.ndarray,
    arm_posture: np.ndarray,
    damping: np.ndarray,
    friction: np.ndarray,
    taubar: np.ndarray,
    R_obj: np.ndarray,
    t_obj: np.ndarray,
    Rd: np.ndarray,
    td: np.ndarray,
    twd: np.ndarray,
    accd: np.ndarray,
    grasp_1: np.ndarray,
    R_e: np.ndarray,
    log_R_e: np.ndarray,
    Jlog_R_e: np.ndarray,
    lam: np.ndarray,
    K_D: np.ndarray,
    theta: np.ndarray,
    gravity: np.ndarray,
    split_rule: int,
    internal_split: int,
    f_d: float,
    wrenches: np.ndarray,
    measured: bool,
    integral: np.ndarray,
    dt: float,
    kf_p: float,
    kf_i: float,
    null_damping: float,
    posture_gain: float,
    friction_on: bool,
    friction_velocity: float,
    max_condition: float,
    tau: np.ndarray,
    Y: np.ndarray,
    sr: np.ndarray,
    motion: np.ndarray,
    internal: np.ndarray,
    integral_out: np.ndarray,
    tau_ratio: np.ndarray,
) -> int:
    """One tick for two arms: fill ``tau`` (2, m) [N m], ``Y`` (6, 10), ``sr`` (5, 6) the rows
    ``[e, nu_r, a_r, s, v]``, ``motion`` (2, 12) ``[u_m1; u_m2]`` and ``u_f``, ``internal``
    (12,) the measured internal wrench (NaN when not measured) and ``integral_out`` (12,) the
    updated force integral; return a status (module docstring).

    Arm arrays as in :class:`coop_qp.controllers.arm_buffers.ArmArrays` at the hand frames,
    plus ``arm_C`` (2, m, m) Pinocchio's Coriolis matrix and ``arm_dJ`` (2, 6, m) the hand
    Jacobian's time derivative (world-aligned). ``R_obj, t_obj``: object pose from hand 1;
    ``Rd, td, twd, accd`` the object reference, ``grasp_1`` hand 1 in the object frame
    [m] (hand 1's desired motion, ``desired_hand``); ``R_e = R_1 R_1d^T`` with its ``log3``
    and ``Jlog3``. ``tau_ratio`` (1,) receives the peak ``|tau| / taubar``.
    """
    N = dofs.shape[0]
    m = arm_M.shape[1]
    for i in range(N):
        for j in range(dofs[i]):
            if not (np.isfinite(arm_q[i, j]) and np.isfinite(arm_qd[i, j])):
                return NOT_FINITE
    # -- effector terms at each hand (effector_terms) -------------------------------------
    Lam = np.zeros((N, 6, 6))
    mu = np.zeros((N, 6))
    X = np.zeros((N, m, 6))  # A^-1 J^T
    L = np.zeros((m, m))
    Lc = np.zeros((6, 6))
    for i in range(N):
        n = dofs[i]
        if not chol(arm_M[i], n, L):
            return SINGULAR
        for a in range(n):
            for c in range(6):
                X[i, a, c] = arm_J[i, c, a]
        cho_solve(L, n, X[i, :n])
        Li = np.zeros((6, 6))
        for a in range(6):
            for c in range(6):
                s = 0.0
                for k in range(n):
                    s += arm_J[i, a, k] * X[i, k, c]
                Li[a, c] = s
        if not spd_inverse(Li, 6, Lc, max_condition, Lam[i]):
            return SINGULAR
        bb = np.zeros((n, 1))
        for a in range(n):
            bb[a, 0] = arm_nle[i, a] - arm_g[i, a]
        cho_solve(L, n, bb)
        tmp = np.empty(6)
        for a in range(6):
            s = 0.0
            for k in range(n):
                s += arm_J[i, a, k] * bb[k, 0]
            tmp[a] = s - arm_Jdot[i, a]
        mu[i] = mv(Lam[i], tmp)

    # -- hand 1's desired motion (desired_hand: operational_reference at grasp 1) ---------
    p_1d, nu_d, a_d = point_motion(Rd, td, twd, accd, grasp_1)

    # -- sliding reference at grasp point 1 -----------------------------------------------
    tw1 = arm_twist[0]
    w = tw1[3:6].copy()
    e = np.empty(6)
    e[0:3] = arm_t[0] - p_1d
    e[3:6] = log_R_e
    Rw_d = mv(R_e, nu_d[3:6])
    nu_r = np.empty(6)
    nu_r[0:3] = nu_d[0:3] - lam[0:3] * e[0:3]
    nu_r[3:6] = Rw_d - lam[3:6] * e[3:6]
    e_R_dot = mv(Jlog_R_e, mv(R_e.T.copy(), w - Rw_d))
    a_r = np.empty(6)
    a_r[0:3] = a_d[0:3] - lam[0:3] * (tw1[0:3] - nu_d[0:3])
    a_r[3:6] = cross(w, Rw_d) + mv(R_e, a_d[3:6]) - lam[3:6] * e_R_dot
    s_1 = tw1 - nu_r

    # -- object command and its split ------------------------------------------------------
    p_1 = arm_t[0]
    p_2 = arm_t[1]
    Y[:, :] = object_regressor(R_obj, t_obj - p_1, tw1, nu_r, a_r, gravity)
    v = mv(Y, theta) - K_D * s_1
    K = np.eye(6)
    K[3:6, 0:3] = _skew(p_2 - p_1)
    Kt = K.T.copy()
    u_1 = np.empty(6)
    u_2 = np.empty(6)
    if split_rule == MIN_NORM:
        S = np.eye(6) + mm(K, Kt)
        if not chol(S, 6, Lc):
            return SINGULAR
        y = np.empty((6, 1))
        y[:, 0] = v
        cho_solve(Lc, 6, y)
        u_1[:] = y[:, 0]
        u_2[:] = mv(Kt, u_1)
    else:
        inv = np.zeros((N, 6, 6))
        for i in range(N):
            n = dofs[i]
            Mi = np.zeros((6, 6))
            for a in range(6):
                for c in range(6):
                    s = 0.0
                    for k in range(n):
                        s += arm_J[i, a, k] / taubar[i, k] ** 2 * arm_J[i, c, k]
                    Mi[a, c] = s
            tr = 0.0
            for a in range(6):
                tr += Mi[a, a]
            for a in range(6):
                Mi[a, a] += 1e-9 * max(tr, 1e-300)
            if not chol(Mi, 6, Lc):
                return SINGULAR
            Z = np.eye(6)
            cho_solve(Lc, 6, Z)
            inv[i] = Z
        S = inv[0] + mm(mm(K, inv[1]), Kt)
        S = 0.5 * (S + S.T)
        if not chol(S, 6, Lc):
            return SINGULAR
        y = np.empty((6, 1))
        y[:, 0] = v
        cho_solve(Lc, 6, y)
        u_1[:] = mv(inv[0], y[:, 0])
        u_2[:] = mv(inv[1], mv(Kt, y[:, 0]))

    # -- internal wrench: feedforward + PI --------------------------------------------------
    P = np.zeros((12, 12))
    if internal_split == PAPER:
        D = _skew(p_1 - p_2)
        for a in range(12):
            P[a, a] = 0.5
        for a in range(3):
            P[a, 6 + a] = -0.5
            P[3 + a, 9 + a] = -0.5
            P[6 + a, a] = -0.5
            P[9 + a, 3 + a] = -0.5
        P[3:6, 6:9] = 0.5 * D
        P[9:12, 0:3] = -0.5 * D
    else:
        cen = 0.5 * (p_1 + p_2)
        rel = np.empty((2, 3))
        rel[0] = p_1 - cen
        rel[1] = p_2 - cen
        kappa = 0.0
        for i in range(2):
            kappa += rel[i, 0] ** 2 + rel[i, 1] ** 2 + rel[i, 2] ** 2
        kappa = max(kappa / 2, 1e-12)
        Js = np.zeros((3, 3))
        for i in range(2):
            Si = _skew(rel[i])
            Js += 0.5 * kappa * np.eye(3) - 0.5 * mm(Si, Si)
        Jinv = np.linalg.inv(Js)
        G = np.zeros((12, 6))
        W = np.zeros((6, 12))
        for i in range(2):
            Si = _skew(rel[i])
            for a in range(3):
                G[6 * i + a, a] = 0.5
            G[6 * i : 6 * i + 3, 3:6] = -0.5 * mm(Si, Jinv)
            G[6 * i + 3 : 6 * i + 6, 3:6] = 0.5 * kappa * Jinv
            for a in range(6):
                W[a, 6 * i + a] = 1.0
            W[3:6, 6 * i : 6 * i + 3] = Si
        P = np.eye(12) - mm(G, W)
    d = p_2 - p_1
    dn = np.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
    if dn < 1e-9:
        return EDGE_CASE
    f_target = np.zeros(12)
    f_target[0:3] = f_d * d / dn
    f_target[6:9] = -f_d * d / dn
    correction = np.zeros(12)
    integral_out[:] = integral
    if measured:
        Fc = np.empty(12)
        Fc[0:6] = wrenches[0]
        Fc[6:12] = wrenches[1]
        internal[:] = mv(P, Fc)
        e_f = internal - f_target
        integral_out += e_f * dt
        correction = kf_p * e_f + kf_i * integral_out
    else:
        internal[:] = np.nan
    u_f = mv(P, f_target - correction)

    # -- hand level: each arm's own dynamics, then joint torques ------------------------
    for i in range(N):
        n = dofs[i]
        r_i = arm_t[i] - p_1
        nu_r_i = nu_r.copy()
        nu_r_i[0:3] += cross(nu_r[3:6], r_i)  # twist_shift: v - [r x] w = v + w x r
        a_r_i = a_r.copy()
        a_r_i[0:3] += cross(a_r[3:6], r_i)
        a_r_i[0:3] += cross(nu_r[3:6], cross(w, r_i))
        s_i = arm_twist[i] - nu_r_i
        # dLambda/dt = -Lambda (Jdot A^-1 J^T + its transpose - J A^-1 (C + C^T) A^-1 J^T) Lambda
        Xd = np.zeros((6, 6))
        for a in range(6):
            for c in range(6):
                s = 0.0
                for k in range(n):
                    s += arm_dJ[i, a, k] * X[i, k, c]
                Xd[a, c] = s
        CC = np.zeros((n, n))
        for a in range(n):
            for c in range(n):
                CC[a, c] = arm_C[i, a, c] + arm_C[i, c, a]
        CX = mm(CC, X[i, :n])
        Q = np.zeros((6, 6))
        for a in range(6):
            for c in range(6):
                s = 0.0
                for k in range(n):
                    s += X[i, k, a] * CX[k, c]
                Q[a, c] = Xd[a, c] + Xd[c, a] - s
        Ld = -mm(mm(Lam[i], Q), Lam[i])
        u_m = u_1 if i == 0 else u_2
        u_i = mv(Lam[i], a_r_i) + mu[i] - 0.5 * mv(Ld, s_i) + u_m + u_f[6 * i : 6 * i + 6]
        for a in range(n):
            s = 0.0
            for k in range(6):
                s += arm_J[i, k, a] * u_i[k]
            tau[i, a] = s + arm_g[i, a]
        if n > 6:
            tau0 = np.empty(n)
            for a in range(n):
                tau0[a] = -null_damping * arm_qd[i, a] + posture_gain * (
                    arm_posture[i, a] - arm_q[i, a]
                )
            # (I - J^T Jbar^T) tau0, Jbar^T = Lambda J A^-1 = Lambda X^T
            z = mv(Lam[i], mv(X[i, :n].T.copy(), tau0))
            for a in range(n):
                s = 0.0
                for k in range(6):
                    s += arm_J[i, k, a] * z[k]
                tau[i, a] += tau0[a] - s
        if not passive_torques(
            arm_J[i, :, :n], arm_qd[i, :n], damping[i, :n], friction[i, :n], nu_r_i,
            friction_on, tau[i, :n],
        ):  # fmt: skip
            return SINGULAR
    peak = 0.0
    for i in range(N):
        for a in range(dofs[i]):
            peak = max(peak, abs(tau[i, a]) / taubar[i, a])
    tau_ratio[0] = peak
    sr[0] = e
    sr[1] = nu_r
    sr[2] = a_r
    sr[3] = s_1
    sr[4] = v
    motion[0, 0:6] = u_1
    motion[0, 6:12] = u_2
    motion[1] = u_f
    return OK
