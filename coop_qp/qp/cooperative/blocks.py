"""The weighted QP of one tick (eliminated torques) as a composition of array blocks.

Each block is a small function over preallocated float64 arrays, compiled by
:func:`coop_qp.kernels.jit` (numba when present, plain numpy/Python otherwise: the same
code runs either way). :func:`build_weighted` is the tick: it clears the problem and calls
the blocks in the row order of :func:`coop_qp.qp.cooperative.formulation.build_problem`,
whose readable functions (``constraints.py``, ``contact_constraints.py``, ``costs.py``)
state the same equations with a :class:`~coop_qp.qp.builder.ProblemBuilder`; the tests
compare the two builders' matrices to 1e-12 and check the solutions with a second solver.

Variables ``x = [qdd_1 .. qdd_N, F_1 .. F_N, a]`` (:class:`~coop_qp.qp.cooperative.layout.Layout`);
equalities: rigid grasps (6N), object Newton-Euler (6); inequalities: torque limits
(sum n_i), internal wrench (rows ``keep``), joint limits (sum n_i, when ``horizon > 0``),
friction cones (17 per pad). Data travel in the records below (NamedTuples, which numba
compiles as they are), never as forty positional floats.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from coop_qp.kernels import jit
from coop_qp.kernels.linalg import cho_solve, chol, cross_into, mm, mv

JOINT_LIMIT_SCALE = 10.0  # [rad/s^2]: joint-limit rows divided by it (constraints.py)
NULL_DAMPING = 1e-9  # J J^T + 1e-9 I in the posture projector (costs.null_projector)


class ArmArrays(NamedTuple):
    """Every arm's terms at one tick, stacked and zero-padded to the largest arm (N, m).

    ``dofs`` (N,) int64; ``M`` (N, m, m) [kg m^2]; ``nle`` (N, m) Coriolis, centrifugal and
    gravity torques [N m]; ``J`` (N, 6, m) hand Jacobians and ``Jdot`` (N, 6) hand classical
    accelerations at qdd = 0 (world axes, hand origin); ``R`` (N, 3, 3), ``t`` (N, 3) hand
    placements [m]; ``twist`` (N, 6) hand twists (arm 0's at least) [m/s; rad/s]; ``q``,
    ``qd``, ``posture`` (N, m) [rad], [rad/s]; ``taubar``, ``vmax``, ``qlo``, ``qhi`` the
    limits [N m], [rad/s], [rad]; ``damping`` [N m s/rad], ``friction`` [N m] (zero where
    not compensated)."""

    dofs: np.ndarray
    M: np.ndarray
    nle: np.ndarray
    J: np.ndarray
    Jdot: np.ndarray
    R: np.ndarray
    t: np.ndarray
    twist: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    posture: np.ndarray
    taubar: np.ndarray
    vmax: np.ndarray
    qlo: np.ndarray
    qhi: np.ndarray
    damping: np.ndarray
    friction: np.ndarray


class ObjectArrays(NamedTuple):
    """The believed object: pose ``R``, ``t`` (object frame, from arm 0) [m], operational
    point ``point`` and ``com`` (object frame) [m], ``inertia`` (3, 3) about the COM, body
    axes [kg m^2], ``gravity`` (3,) [m/s^2], ``mass`` [kg], ``g0`` ``|gravity|`` [m/s^2]."""

    R: np.ndarray
    t: np.ndarray
    point: np.ndarray
    com: np.ndarray
    inertia: np.ndarray
    gravity: np.ndarray
    mass: float
    g0: float


class Target(NamedTuple):
    """The reference of the object frame at one tick: ``R``, ``t`` [m], ``twist`` [m/s; rad/s],
    ``acceleration`` [m/s^2; rad/s^2] (world axes, object origin) and ``rot_error``
    ``log3(R_d R^T)`` [rad]; ``Kp``, ``Kd`` (6,) tracking gains [1/s^2], [1/s]."""

    R: np.ndarray
    t: np.ndarray
    twist: np.ndarray
    acceleration: np.ndarray
    rot_error: np.ndarray
    Kp: np.ndarray
    Kd: np.ndarray


class Weights(NamedTuple):
    """Costs and horizons: ``tracking`` (6,) [s^4/m^2, s^4/rad^2], ``effort`` [-],
    ``posture`` [s^4/rad^2] with ``posture_kp`` [1/s^2], ``posture_kd`` [1/s],
    ``regularization`` [s^4/rad^2], ``horizon`` of the joint limits [s] (<= 0: off),
    ``friction_velocity`` v0 of the dry-friction feed-forward [rad/s]."""

    tracking: np.ndarray
    effort: float
    posture: float
    posture_kp: float
    posture_kd: float
    regularization: float
    horizon: float
    friction_velocity: float


class Internal(NamedTuple):
    """Internal-wrench bounds: ``P_body`` (6N, 6N) projector for the grasp points in the
    object frame, ``keep`` its bounded rows (empty: no bounds), ``scales`` (6N,) the bounds
    [N; N m], ``offset`` (6N,) measured - planned grasp wrenches [N; N m] (the outer loop)."""

    P_body: np.ndarray
    keep: np.ndarray
    scales: np.ndarray
    offset: np.ndarray


class Pads(NamedTuple):
    """Friction pads (K of them): ``arm`` (K,) int64 the arm of each, ``cones`` (K, 16, 6)
    cone rows in contact axes with the margin added to the f_z column, ``lengths`` (K, 3)
    the centring cost's ``(Y, X, mu_c (X + Y))`` [m], ``min_force``, ``max_force`` [N],
    ``centring`` the centring weight [-]."""

    arm: np.ndarray
    cones: np.ndarray
    lengths: np.ndarray
    min_force: float
    max_force: float
    centring: float


class QPArrays(NamedTuple):
    """The problem ``min 1/2 x^T H x + g^T x`` s.t. ``A x = b``, ``l <= C x <= u``, written in
    place; ``bias`` (N, m) the torque at ``qdd = 0, F = 0`` [N m], ``P`` (6N, 6N) the world
    internal-wrench projector, ``a_star`` (6,) the desired acceleration (outputs)."""

    H: np.ndarray
    g: np.ndarray
    A: np.ndarray
    b: np.ndarray
    C: np.ndarray
    l: np.ndarray
    u: np.ndarray
    bias: np.ndarray
    P: np.ndarray
    a_star: np.ndarray


# -- the object and its reference ----------------------------------------------------------


@jit
def operational_state(
    obj: ObjectArrays, hand0_twist: np.ndarray, hand0_t: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Position [m] and twist [m/s; rad/s] of the operational point O from arm 0's hand (a
    rigid grasp: the object moves with the hand), world axes."""
    tmp = np.empty(3)
    rc = mv(obj.R, obj.point)
    w = hand0_twist[3:6]
    cross_into(w, obj.t - hand0_t, tmp)
    v_obj = hand0_twist[0:3] + tmp
    cross_into(w, rc, tmp)
    nu = np.empty(6)
    nu[0:3] = v_obj + tmp
    nu[3:6] = w
    return obj.t + rc, nu


@jit
def desired_acceleration(
    target: Target, point: np.ndarray, p: np.ndarray, nu: np.ndarray, a_star: np.ndarray
) -> np.ndarray:
    """``F* = a_d + K_d (nu_d - nu) + K_p e`` into ``a_star`` [m/s^2; rad/s^2]; returns the
    desired twist of O ``nu_d`` (:func:`coop_qp.models.trajectory.operational_reference`)."""
    tmp, tmp2, c2 = np.empty(3), np.empty(3), np.empty(3)
    rcd = mv(target.R, point)
    wd = target.twist[3:6]
    dwd = target.acceleration[3:6]
    nud = np.empty(6)
    cross_into(wd, rcd, tmp)
    nud[0:3] = target.twist[0:3] + tmp
    nud[3:6] = wd
    cross_into(dwd, rcd, tmp)
    cross_into(wd, rcd, tmp2)
    cross_into(wd, tmp2, c2)
    for k in range(3):
        e = target.t[k] + rcd[k] - p[k]
        ad = target.acceleration[k] + tmp[k] + c2[k]
        a_star[k] = ad + target.Kd[k] * (nud[k] - nu[k]) + target.Kp[k] * e
        r = 3 + k
        a_star[r] = dwd[k] + target.Kd[r] * (nud[r] - nu[r]) + target.Kp[r] * target.rot_error[k]
    return nud


@jit
def object_terms(obj: ObjectArrays, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``Lambda`` (6, 6) and ``mu + p`` (6,) of the believed object at O, world axes
    (:func:`coop_qp.models.rigid_object.object_terms`, whose block this becomes when that
    module has its compiled form: one home for the object terms)."""
    tmp, tmp2 = np.empty(3), np.empty(3)
    R, m = obj.R, obj.mass
    I_w = mm(mm(R, obj.inertia), R.T)
    c = mv(R, obj.com - obj.point)
    Cm = np.zeros((3, 3))
    Cm[0, 1], Cm[0, 2], Cm[1, 2] = -c[2], c[1], -c[0]
    Cm[1, 0], Cm[2, 0], Cm[2, 1] = c[2], -c[1], c[0]
    Lam = np.empty((6, 6))
    Lam[0:3, 0:3] = m * np.eye(3)
    Lam[0:3, 3:6] = -m * Cm
    Lam[3:6, 0:3] = m * Cm
    Lam[3:6, 3:6] = I_w - m * mm(Cm, Cm)
    cross_into(w, c, tmp)
    cross_into(w, tmp, tmp2)
    centripetal = m * tmp2
    h = np.empty(6)
    weight = m * obj.gravity
    h[0:3] = centripetal - weight
    cross_into(w, mv(I_w, w), tmp)
    cross_into(c, centripetal - weight, tmp2)
    h[3:6] = tmp + tmp2
    return Lam, h


# -- equalities ---------------------------------------------------------------------------


@jit
def grasp_rows(arms: ArmArrays, p: np.ndarray, w: np.ndarray, qp: QPArrays) -> None:
    """``J_i qdd_i - X(r_i) a = [w x (w x r_i); 0] - Jdot_i qd_i`` (rows 6i..6i+5), with
    ``r_i = p_i - O`` (:func:`~coop_qp.qp.cooperative.constraints.add_rigid_grasps`)."""
    N = arms.dofs.shape[0]
    ia = int(np.sum(arms.dofs)) + 6 * N
    A, b = qp.A, qp.b
    tmp, tmp2 = np.empty(3), np.empty(3)
    k = 0
    for i in range(N):
        ni = arms.dofs[i]
        r = arms.t[i] - p
        for row in range(6):
            for j in range(ni):
                A[6 * i + row, k + j] = arms.J[i, row, j]
            A[6 * i + row, ia + row] = -1.0
        # -X(r) = -[[I, -[r x]], [0, I]]: the -[r x] block enters with a plus sign
        A[6 * i + 0, ia + 4], A[6 * i + 0, ia + 5] = -r[2], r[1]
        A[6 * i + 1, ia + 3], A[6 * i + 1, ia + 5] = r[2], -r[0]
        A[6 * i + 2, ia + 3], A[6 * i + 2, ia + 4] = -r[1], r[0]
        cross_into(w, r, tmp)
        cross_into(w, tmp, tmp2)
        for row in range(3):
            b[6 * i + row] = tmp2[row] - arms.Jdot[i, row]
            b[6 * i + 3 + row] = 0.0 - arms.Jdot[i, 3 + row]
        k += ni


@jit
def newton_euler_rows(
    arms: ArmArrays, p: np.ndarray, Lam: np.ndarray, h: np.ndarray, scale: float, qp: QPArrays
) -> None:
    """``(Lambda a - sum_i W(r_i) F_i) / scale = -(mu + p) / scale`` (the last 6 rows),
    ``W = [[I, 0], [[r x], I]]``
    (:func:`~coop_qp.qp.cooperative.constraints.add_object_dynamics`)."""
    N = arms.dofs.shape[0]
    iF = int(np.sum(arms.dofs))
    ia = iF + 6 * N
    e0 = 6 * N
    A, b = qp.A, qp.b
    s = 1.0 / scale
    for i in range(N):
        r = arms.t[i] - p
        c = iF + 6 * i
        for row in range(6):
            A[e0 + row, c + row] = -s
        A[e0 + 3, c + 1], A[e0 + 3, c + 2] = s * r[2], -s * r[1]
        A[e0 + 4, c + 0], A[e0 + 4, c + 2] = -s * r[2], s * r[0]
        A[e0 + 5, c + 0], A[e0 + 5, c + 1] = s * r[1], -s * r[0]
    for row in range(6):
        for col in range(6):
            A[e0 + row, ia + col] = s * Lam[row, col]
        b[e0 + row] = -s * h[row]


# -- torques ---------------------------------------------------------------------------------------


@jit
def torque_bias(
    arms: ArmArrays, nu_d: np.ndarray, p: np.ndarray, v0: float, bias: np.ndarray
) -> None:
    """``bias_i = nle_i + D_i qd_i + F_i tanh(qd_ref_i / v0)`` [N m]: the torque at ``qdd = 0``,
    ``F = 0`` with the passive compensation (:mod:`coop_qp.arms.friction`); ``qd_ref_i`` the
    least-norm joint velocity that gives O's desired twist ``nu_d``, computed only for an
    arm with dry friction to compensate."""
    N = arms.dofs.shape[0]
    for i in range(N):
        ni = arms.dofs[i]
        dry = False
        for j in range(ni):
            bias[i, j] = arms.nle[i, j] + arms.damping[i, j] * arms.qd[i, j]
            dry = dry or arms.friction[i, j] != 0.0
        if not dry:
            continue
        # J_o: O as a point of hand i, v_O = v + w x (O - p_i)
        r = p - arms.t[i]
        Jo = np.empty((6, ni))
        col = np.empty(3)
        for j in range(ni):
            cross_into(arms.J[i, 3:6, j], r, col)
            for row in range(3):
                Jo[row, j] = arms.J[i, row, j] + col[row]
                Jo[3 + row, j] = arms.J[i, 3 + row, j]
        rcond = np.finfo(np.float64).eps * max(6, ni)
        qd_ref = np.linalg.lstsq(Jo, nu_d, rcond)[0]
        for j in range(ni):
            bias[i, j] += arms.friction[i, j] * np.tanh(qd_ref[j] / v0)


@jit
def torque_rows(arms: ArmArrays, effort: float, qp: QPArrays) -> None:
    """Rows ``(A_i qdd_i + J_i^T F_i) / taubar`` in ``[-1, 1] - bias / taubar`` (the first
    inequalities) and the effort cost ``effort |tau / taubar|^2``
    (:func:`~coop_qp.qp.cooperative.constraints.add_torque_limits`, ``costs.add_effort``)."""
    N = arms.dofs.shape[0]
    iF = int(np.sum(arms.dofs))
    H, g, C, lo, hi, bias = qp.H, qp.g, qp.C, qp.l, qp.u, qp.bias
    k = 0
    for i in range(N):
        ni = arms.dofs[i]
        m_i = ni + 6
        Ti = np.zeros((ni, m_i))
        cols = np.empty(m_i, dtype=np.int64)
        for j in range(ni):
            cols[j] = k + j
        for j in range(6):
            cols[ni + j] = iF + 6 * i + j
        for row in range(ni):
            s = 1.0 / arms.taubar[i, row]
            for j in range(ni):
                Ti[row, j] = s * arms.M[i, row, j]
            for j in range(6):
                Ti[row, ni + j] = s * arms.J[i, j, row]
            for col in range(m_i):
                C[k + row, cols[col]] = Ti[row, col]
            lo[k + row] = -1.0 - s * bias[i, row]
            hi[k + row] = 1.0 - s * bias[i, row]
        if effort > 0.0:
            for row in range(ni):
                mrow = -(1.0 / arms.taubar[i, row]) * bias[i, row]
                for c1 in range(m_i):
                    v1 = Ti[row, c1]
                    if v1 == 0.0:
                        continue
                    g[cols[c1]] -= 2.0 * (effort * v1) * mrow
                    for c2 in range(m_i):
                        H[cols[c1], cols[c2]] += 2.0 * v1 * (effort * Ti[row, c2])
        k += ni


@jit
def joint_limit_bounds(
    q: float, qd: float, vmax: float, qlo: float, qhi: float, h: float
) -> tuple[float, float]:
    """Acceleration bounds [rad/s^2] that keep, over ``h`` [s] at constant acceleration,
    ``|qd| <= vmax`` and ``qlo <= q <= qhi``
    (:func:`~coop_qp.qp.cooperative.constraints.joint_limit_accelerations`)."""
    lower = max((-vmax - qd) / h, 2.0 * (qlo - q - qd * h) / h**2)
    upper = min((vmax - qd) / h, 2.0 * (qhi - q - qd * h) / h**2)
    return lower, upper


@jit
def joint_limit_rows(arms: ArmArrays, horizon: float, row0: int, qp: QPArrays) -> None:
    """Rows ``qdd / 10`` within the joint-limit bounds / 10, from row ``row0``."""
    N = arms.dofs.shape[0]
    k = 0
    s = 1.0 / JOINT_LIMIT_SCALE
    for i in range(N):
        for j in range(arms.dofs[i]):
            lower, upper = joint_limit_bounds(
                arms.q[i, j], arms.qd[i, j], arms.vmax[i, j], arms.qlo[i, j], arms.qhi[i, j],
                horizon,
            )  # fmt: skip
            qp.C[row0 + k + j, k + j] = s
            qp.l[row0 + k + j] = lower / JOINT_LIMIT_SCALE
            qp.u[row0 + k + j] = upper / JOINT_LIMIT_SCALE
        k += arms.dofs[i]


# -- internal wrench and friction pads -------------------------------------------------------


@jit
def internal_rows(R: np.ndarray, internal: Internal, row0: int, iF: int, qp: QPArrays) -> None:
    """``P = Rb P_body Rb^T`` into ``qp.P``, and the bounded rows ``|(P (F + d))_k| <= s_k``
    divided by ``s_k`` from row ``row0``
    (:func:`~coop_qp.qp.cooperative.constraints.add_internal_wrench_bounds`)."""
    P_body, P = internal.P_body, qp.P
    m6 = P.shape[0]
    tmpP = np.empty((m6, m6))
    for bi in range(m6 // 3):
        for col in range(m6):
            for r1 in range(3):
                acc = 0.0
                for r2 in range(3):
                    acc += R[r1, r2] * P_body[3 * bi + r2, col]
                tmpP[3 * bi + r1, col] = acc
    for row in range(m6):
        for bj in range(m6 // 3):
            for c1 in range(3):
                acc = 0.0
                for c2 in range(3):
                    acc += tmpP[row, 3 * bj + c2] * R[c1, c2]
                P[row, 3 * bj + c1] = acc
    for kk in range(internal.keep.shape[0]):
        row = internal.keep[kk]
        shift = 0.0
        for col in range(m6):
            v = P[row, col] / internal.scales[row]
            qp.C[row0 + kk, iF + col] = v
            shift += v * internal.offset[col]
        qp.l[row0 + kk] = -1.0 - shift
        qp.u[row0 + kk] = 1.0 - shift


@jit
def cone_rows(
    arms: ArmArrays, pads: Pads, offset: np.ndarray, scale: float, row0: int, qp: QPArrays
) -> None:
    """Per pad: its 16 cone rows ``H blockdiag(R^T, R^T) (F + d) <= 0`` and the normal force
    ``min_force <= n . (f + d) <= max_force``, divided by ``scale`` [N], from row ``row0``
    (:func:`~coop_qp.qp.cooperative.contact_constraints.cone_rows`)."""
    iF = int(np.sum(arms.dofs))
    s = 1.0 / scale
    row = row0
    for k in range(pads.arm.shape[0]):
        i = pads.arm[k]
        R = arms.R[i]
        c0 = iF + 6 * i
        d = offset[6 * i : 6 * i + 6]
        n_rows = pads.cones.shape[1]
        for r in range(n_rows + 1):
            shift = 0.0
            for half in range(2):
                for c in range(3):
                    if r < n_rows:  # H[:, 3 half : 3 half + 3] R^T
                        v = 0.0
                        for e in range(3):
                            v += pads.cones[k, r, 3 * half + e] * R[c, e]
                    else:  # the normal row: [R[:, 2]; 0]
                        v = R[c, 2] if half == 0 else 0.0
                    qp.C[row + r, c0 + 3 * half + c] = v * s
                    shift += v * d[3 * half + c]
            if r < n_rows:
                qp.l[row + r] = -np.inf
                qp.u[row + r] = 0.0 - shift * s
            else:
                qp.l[row + r] = pads.min_force * s - shift * s
                qp.u[row + r] = pads.max_force * s - shift * s
        row += n_rows + 1


@jit
def pad_centring_cost(arms: ArmArrays, pads: Pads, scale: float, qp: QPArrays) -> None:
    """``w sum_pads |(R^T tau) / lengths / scale|^2`` on the pads' moments
    (:func:`~coop_qp.qp.cooperative.contact_constraints.add_pad_centring`)."""
    if pads.centring <= 0.0:
        return
    iF = int(np.sum(arms.dofs))
    for k in range(pads.arm.shape[0]):
        i = pads.arm[k]
        R = arms.R[i]
        c0 = iF + 6 * i + 3
        Mk = np.empty((3, 3))
        for r in range(3):
            for c in range(3):
                Mk[r, c] = R[c, r] / pads.lengths[k, r] / scale
        Hk = 2.0 * mm(Mk.T, pads.centring * Mk)
        for r in range(3):
            for c in range(3):
                qp.H[c0 + r, c0 + c] += Hk[r, c]


# -- costs -----------------------------------------------------------------------------------------


@jit
def posture_cost(arms: ArmArrays, weights: Weights, qp: QPArrays) -> bool:
    """``w |N_i (qdd_i - qdd_i*)|^2`` per redundant arm, ``N_i = I - J^T (J J^T + 1e-9 I)^-1 J``,
    ``qdd* = k_p (q_0 - q) - k_d qd`` (:func:`~coop_qp.qp.cooperative.costs.add_posture`);
    False for a non-finite Jacobian."""
    if weights.posture <= 0.0:
        return True
    k = 0
    for i in range(arms.dofs.shape[0]):
        ni = arms.dofs[i]
        if ni > 6:
            J = arms.J[i, :, :ni]
            JJt = mm(J, J.T) + NULL_DAMPING * np.eye(6)
            L6 = np.empty((6, 6))
            X = J.copy()
            if not chol(JJt, 6, L6):
                return False
            cho_solve(L6, 6, X)
            Nm = np.eye(ni) - mm(J.T, X)
            target = np.empty(ni)
            for j in range(ni):
                target[j] = (
                    weights.posture_kp * (arms.posture[i, j] - arms.q[i, j])
                    - weights.posture_kd * arms.qd[i, j]
                )
            WM = weights.posture * Nm
            Hp = 2.0 * mm(Nm.T, WM)
            gp = 2.0 * mv(WM.T, mv(Nm, target))
            for r1 in range(ni):
                qp.g[k + r1] -= gp[r1]
                for r2 in range(ni):
                    qp.H[k + r1, k + r2] += Hp[r1, r2]
        k += ni
    return True


@jit
def tracking_cost(weights: Weights, mass: float, iF: int, qp: QPArrays) -> None:
    """``sum_k w_k (a_k - F*_k)^2`` and the regularization ``eps (|qdd|^2 + |F/(m g)|^2 + |a|^2)``
    (:func:`~coop_qp.qp.cooperative.costs.add_tracking`, ``add_regularization``), then
    ``H`` made exactly symmetric."""
    H, g = qp.H, qp.g
    n = H.shape[0]
    ia = n - 6
    for kk in range(6):
        H[ia + kk, ia + kk] += 2.0 * weights.tracking[kk]
        g[ia + kk] -= 2.0 * weights.tracking[kk] * qp.a_star[kk]
    eps = weights.regularization
    if eps > 0.0:
        wF = eps / (mass * 9.81) ** 2
        for kk in range(n):
            H[kk, kk] += 2.0 * (wF if iF <= kk < ia else eps)
    for r1 in range(n):
        for r2 in range(r1 + 1, n):
            s = 0.5 * (H[r1, r2] + H[r2, r1])
            H[r1, r2] = s
            H[r2, r1] = s


# -- the tick --------------------------------------------------------------------------------------


@jit
def build_weighted(
    arms: ArmArrays,
    obj: ObjectArrays,
    target: Target,
    weights: Weights,
    internal: Internal,
    pads: Pads,
    qp: QPArrays,
) -> bool:
    """Fill ``qp`` for one tick; False for a non-finite joint state or hand Jacobian (the
    arrays then hold nothing to use: the caller runs the readable builder, which names the
    bad state)."""
    N = arms.dofs.shape[0]
    nJ = 0
    for i in range(N):
        nJ += arms.dofs[i]
        for j in range(arms.dofs[i]):
            if not (np.isfinite(arms.q[i, j]) and np.isfinite(arms.qd[i, j])):
                return False
    qp.H[:, :] = 0.0
    qp.g[:] = 0.0
    qp.A[:, :] = 0.0
    qp.C[:, :] = 0.0
    p, nu = operational_state(obj, arms.twist[0], arms.t[0])
    nu_d = desired_acceleration(target, obj.point, p, nu, qp.a_star)
    Lam, h = object_terms(obj, nu[3:6])
    grasp_rows(arms, p, nu[3:6], qp)
    weight = obj.mass * obj.g0
    newton_euler_rows(arms, p, Lam, h, weight, qp)
    torque_bias(arms, nu_d, p, weights.friction_velocity, qp.bias)
    torque_rows(arms, weights.effort, qp)
    row = nJ
    internal_rows(obj.R, internal, row, nJ, qp)
    row += internal.keep.shape[0]
    if weights.horizon > 0.0:
        joint_limit_rows(arms, weights.horizon, row, qp)
        row += nJ
    cone_rows(arms, pads, internal.offset, weight, row, qp)
    pad_centring_cost(arms, pads, weight, qp)
    if not posture_cost(arms, weights, qp):
        return False
    tracking_cost(weights, obj.mass, nJ, qp)
    return True


@jit
def decode_torques(
    arms: ArmArrays, qp: QPArrays, x: np.ndarray, tau: np.ndarray, internal: np.ndarray
) -> float:
    """``tau_i = A_i qdd_i + J_i^T F_i + bias_i`` clipped to the limits into ``tau`` (N, m),
    the internal wrench ``P F`` into ``internal`` (N, 6); returns the peak ``|tau|/taubar``."""
    N = arms.dofs.shape[0]
    nJ = int(np.sum(arms.dofs))
    k = 0
    peak = 0.0
    for i in range(N):
        ni = arms.dofs[i]
        for row in range(ni):
            acc = 0.0
            for j in range(ni):
                acc += arms.M[i, row, j] * x[k + j]
            for j in range(6):
                acc += arms.J[i, j, row] * x[nJ + 6 * i + j]
            lim = arms.taubar[i, row]
            v = min(max(acc + qp.bias[i, row], -lim), lim)
            tau[i, row] = v
            peak = max(peak, abs(v) / lim)
        k += ni
    P = qp.P
    for row in range(P.shape[0]):
        acc = 0.0
        for col in range(P.shape[0]):
            acc += P[row, col] * x[nJ + col]
        internal[row // 6, row % 6] = acc
    return peak
