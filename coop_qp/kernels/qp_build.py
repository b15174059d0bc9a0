"""The whole-body QP of one tick (weighted variant, eliminated torques), compiled.

The same equations as :func:`coop_qp.qp.cooperative.model.tick_model` followed by
:func:`coop_qp.qp.cooperative.formulation.build_problem` (``docs/qp.md``), written as loops
over preallocated arrays, in the same row and variable order; the tests compare the
matrices with the reference builder's to 1e-12 and the torques to 1e-9. Nothing here
knows a robot: the caller stacks each arm's Pinocchio terms into the ``arm_*`` arrays.

Variables ``x = [qdd_1 .. qdd_N, F_1 .. F_N, a]``; equalities: rigid grasps (6N), object
Newton-Euler (6); inequalities: torque limits (sum n_i), internal wrench (rows ``keep``),
joint limits (sum n_i, when ``horizon > 0``).
"""

from __future__ import annotations

import numpy as np

from coop_qp.kernels import jit
from coop_qp.kernels.linalg import cho_solve, chol, cross_into, mm, mv


@jit
def build_qp(
    dofs: np.ndarray,
    arm_M: np.ndarray,
    arm_nle: np.ndarray,
    arm_g: np.ndarray,
    arm_J: np.ndarray,
    arm_Jdot: np.ndarray,
    arm_t: np.ndarray,
    arm_q: np.ndarray,
    arm_qd: np.ndarray,
    arm_posture: np.ndarray,
    damping: np.ndarray,
    taubar: np.ndarray,
    vmax: np.ndarray,
    qlo: np.ndarray,
    qhi: np.ndarray,
    hand0_twist: np.ndarray,
    hand0_t: np.ndarray,
    R: np.ndarray,
    t_obj: np.ndarray,
    point: np.ndarray,
    mass: float,
    gravity: np.ndarray,
    g0: float,
    com: np.ndarray,
    inertia: np.ndarray,
    Rd: np.ndarray,
    td: np.ndarray,
    twd: np.ndarray,
    accd: np.ndarray,
    rot_error: np.ndarray,
    Kp: np.ndarray,
    Kd: np.ndarray,
    P_body: np.ndarray,
    keep: np.ndarray,
    bound_scales: np.ndarray,
    horizon: float,
    w_track: np.ndarray,
    w_effort: float,
    w_posture: float,
    posture_kp: float,
    posture_kd: float,
    eps: float,
    H: np.ndarray,
    g: np.ndarray,
    A: np.ndarray,
    b: np.ndarray,
    C: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    bias: np.ndarray,
    P: np.ndarray,
    a_star: np.ndarray,
) -> bool:
    """Fill ``H, g, A, b, C, lo, hi`` (and ``bias`` (N, nmax) ``b + g + D qd``, ``P`` the
    world internal-wrench projector, ``a_star`` the desired acceleration) in place; False
    for a non-finite joint state or hand Jacobian (the arrays then hold nothing to use: the
    caller runs the reference code, which names the bad state).

    Arm arrays are stacked per arm and padded to the largest arm: ``arm_M`` (N, m, m) joint
    inertia, ``arm_nle``/``arm_g`` (N, m) [N m], ``arm_J`` (N, 6, m) hand Jacobians (world
    axes), ``arm_Jdot`` (N, 6) hand classical accelerations at qdd = 0, ``arm_t`` (N, 3)
    hand origins [m]. ``R, t_obj``: object pose from arm 0; ``Rd, td, twd, accd`` the
    reference; ``rot_error`` ``log3(R_d R^T)`` [rad]. ``bound_scales`` (6N,) the internal
    bounds (ignored when ``keep`` is empty); ``horizon <= 0``: no joint limits.
    """
    N = dofs.shape[0]
    nJ = 0
    for i in range(N):
        nJ += dofs[i]
        for j in range(dofs[i]):
            if not (np.isfinite(arm_q[i, j]) and np.isfinite(arm_qd[i, j])):
                return False
    iF = nJ
    ia = nJ + 6 * N
    n = ia + 6
    H[:, :] = 0.0
    g[:] = 0.0
    A[:, :] = 0.0
    C[:, :] = 0.0
    tmp = np.empty(3)
    tmp2 = np.empty(3)

    # -- object state at the operational point (tick_model) ---------------------------
    rc = mv(R, point)
    w = hand0_twist[3:6]
    r0 = t_obj - hand0_t
    cross_into(w, r0, tmp)
    v_obj = hand0_twist[0:3] + tmp
    p = t_obj + rc
    cross_into(w, rc, tmp)
    nu = np.empty(6)
    nu[0:3] = v_obj + tmp
    nu[3:6] = w
    # operational_reference
    rcd = mv(Rd, point)
    wd = twd[3:6]
    dwd = accd[3:6]
    pd = td + rcd
    nud = np.empty(6)
    cross_into(wd, rcd, tmp)
    nud[0:3] = twd[0:3] + tmp
    nud[3:6] = wd
    ad = np.empty(6)
    cross_into(dwd, rcd, tmp)
    cross_into(wd, rcd, tmp2)
    c2 = np.empty(3)
    cross_into(wd, tmp2, c2)
    ad[0:3] = accd[0:3] + tmp + c2
    ad[3:6] = dwd
    err = np.empty(6)
    err[0:3] = pd - p
    err[3:6] = rot_error
    for k in range(6):
        a_star[k] = ad[k] + Kd[k] * (nud[k] - nu[k]) + Kp[k] * err[k]

    # -- object terms (rigid_object.object_terms) ---------------------------------------
    I_w = mm(mm(R, inertia), R.T)
    c = mv(R, com - point)
    Cm = np.zeros((3, 3))
    Cm[0, 1] = -c[2]
    Cm[0, 2] = c[1]
    Cm[1, 0] = c[2]
    Cm[1, 2] = -c[0]
    Cm[2, 0] = -c[1]
    Cm[2, 1] = c[0]
    Lam = np.empty((6, 6))
    Lam[0:3, 0:3] = mass * np.eye(3)
    Lam[0:3, 3:6] = -mass * Cm
    Lam[3:6, 0:3] = mass * Cm
    Lam[3:6, 3:6] = I_w - mass * mm(Cm, Cm)
    cross_into(w, c, tmp)
    cross_into(w, tmp, tmp2)
    centripetal = mass * tmp2
    muv = np.empty(6)
    muv[0:3] = centripetal
    cross_into(w, mv(I_w, w), tmp)
    cross_into(c, centripetal, tmp2)
    muv[3:6] = tmp + tmp2
    weight = mass * gravity
    pv = np.empty(6)
    pv[0:3] = -weight
    cross_into(c, weight, tmp)
    pv[3:6] = -tmp

    # -- equalities: rigid grasps, then object Newton-Euler -----------------------------
    s_ne = 1.0 / (mass * g0)
    k = 0
    for i in range(N):
        ni = dofs[i]
        r = arm_t[i] - p
        for row in range(6):
            for j in range(ni):
                A[6 * i + row, k + j] = arm_J[i, row, j]
            A[6 * i + row, ia + row] = -1.0
        # -X(r) = -[[I, -[r x]], [0, I]]: the -[r x] block enters with a plus sign
        A[6 * i + 0, ia + 4] = -r[2]
        A[6 * i + 0, ia + 5] = r[1]
        A[6 * i + 1, ia + 3] = r[2]
        A[6 * i + 1, ia + 5] = -r[0]
        A[6 * i + 2, ia + 3] = -r[1]
        A[6 * i + 2, ia + 4] = r[0]
        cross_into(w, r, tmp)
        cross_into(w, tmp, tmp2)
        for row in range(3):
            b[6 * i + row] = tmp2[row] - arm_Jdot[i, row]
        for row in range(3, 6):
            b[6 * i + row] = 0.0 - arm_Jdot[i, row]
        # object dynamics: -s W(r_i) at F_i, W = [[I, 0], [[r x], I]]
        e0 = 6 * N
        for row in range(6):
            A[e0 + row, iF + 6 * i + row] = -s_ne
        A[e0 + 3, iF + 6 * i + 1] = -s_ne * -r[2]
        A[e0 + 3, iF + 6 * i + 2] = -s_ne * r[1]
        A[e0 + 4, iF + 6 * i + 0] = -s_ne * r[2]
        A[e0 + 4, iF + 6 * i + 2] = -s_ne * -r[0]
        A[e0 + 5, iF + 6 * i + 0] = -s_ne * -r[1]
        A[e0 + 5, iF + 6 * i + 1] = -s_ne * r[0]
        k += ni
    e0 = 6 * N
    for row in range(6):
        for col in range(6):
            A[e0 + row, ia + col] = s_ne * Lam[row, col]
        b[e0 + row] = -s_ne * (muv[row] + pv[row])

    # -- torque rows, effort cost, joint limits, posture cost ---------------------------
    nk = keep.shape[0]
    jl0 = nJ + nk
    k = 0
    for i in range(N):
        ni = dofs[i]
        for j in range(ni):
            bb = arm_nle[i, j] - arm_g[i, j]
            bias[i, j] = bb + arm_g[i, j] + damping[i, j] * arm_qd[i, j]
        # torque rows s * [A_i, J_i^T] and the effort cost 2 w M^T M, -2 w M^T m
        m_i = ni + 6
        Ti = np.zeros((ni, m_i))
        cols = np.empty(m_i, dtype=np.int64)
        for j in range(ni):
            cols[j] = k + j
        for j in range(6):
            cols[ni + j] = iF + 6 * i + j
        for row in range(ni):
            s = 1.0 / taubar[i, row]
            for j in range(ni):
                Ti[row, j] = s * arm_M[i, row, j]
            for j in range(6):
                Ti[row, ni + j] = s * arm_J[i, j, row]
            for col in range(m_i):
                C[k + row, cols[col]] = Ti[row, col]
            lo[k + row] = -1.0 - s * bias[i, row]
            hi[k + row] = 1.0 - s * bias[i, row]
        if w_effort > 0.0:
            for row in range(ni):
                mrow = -(1.0 / taubar[i, row]) * bias[i, row]
                for c1 in range(m_i):
                    v1 = Ti[row, c1]
                    if v1 == 0.0:
                        continue
                    g[cols[c1]] -= 2.0 * (w_effort * v1) * mrow
                    for c2_ in range(m_i):
                        H[cols[c1], cols[c2_]] += 2.0 * v1 * (w_effort * Ti[row, c2_])
        if horizon > 0.0:
            h = horizon
            for j in range(ni):
                qq = arm_q[i, j]
                vv = arm_qd[i, j]
                lower = max((-vmax[i, j] - vv) / h, 2.0 * (qlo[i, j] - qq - vv * h) / h**2)
                upper = min((vmax[i, j] - vv) / h, 2.0 * (qhi[i, j] - qq - vv * h) / h**2)
                C[jl0 + k + j, k + j] = 1.0 / 10.0
                lo[jl0 + k + j] = lower / 10.0
                hi[jl0 + k + j] = upper / 10.0
        if w_posture > 0.0 and ni > 6:
            # Nm = I - J^T (J J^T + 1e-9 I)^-1 J; cost w |Nm (qdd - target)|^2
            J = arm_J[i, :, :ni]
            JJt = mm(J, J.T) + 1e-9 * np.eye(6)
            L6 = np.empty((6, 6))
            X = J.copy()
            if not chol(JJt, 6, L6):  # J J^T + 1e-9 I: only a non-finite J fails
                return False
            cho_solve(L6, 6, X)
            Nm = np.eye(ni) - mm(J.T, X)
            target = np.empty(ni)
            for j in range(ni):
                target[j] = (
                    posture_kp * (arm_posture[i, j] - arm_q[i, j]) - posture_kd * arm_qd[i, j]
                )
            WM = w_posture * Nm
            Hp = 2.0 * mm(Nm.T, WM)
            gp = 2.0 * mv(WM.T, mv(Nm, target))
            for r1 in range(ni):
                g[k + r1] -= gp[r1]
                for r2 in range(ni):
                    H[k + r1, k + r2] += Hp[r1, r2]
        k += ni

    # -- internal wrench rows: P = Rb P_body Rb^T, bounded rows of P / bounds -----------
    m6 = 6 * N
    tmpP = np.empty((m6, m6))
    for bi in range(2 * N):
        for col in range(m6):
            for r1 in range(3):
                acc = 0.0
                for r2 in range(3):
                    acc += R[r1, r2] * P_body[3 * bi + r2, col]
                tmpP[3 * bi + r1, col] = acc
    for row in range(m6):
        for bj in range(2 * N):
            for c1 in range(3):
                acc = 0.0
                for c2_ in range(3):
                    acc += tmpP[row, 3 * bj + c2_] * R[c1, c2_]
                P[row, 3 * bj + c1] = acc
    for kk in range(nk):
        row = keep[kk]
        for col in range(m6):
            C[nJ + kk, iF + col] = P[row, col] / bound_scales[row]
        lo[nJ + kk] = -1.0
        hi[nJ + kk] = 1.0

    # -- tracking and regularization costs ----------------------------------------------
    for kk in range(6):
        H[ia + kk, ia + kk] += 2.0 * w_track[kk]
        g[ia + kk] -= 2.0 * w_track[kk] * a_star[kk]
    if eps > 0.0:
        wF = eps / (mass * 9.81) ** 2
        for kk in range(n):
            H[kk, kk] += 2.0 * (wF if iF <= kk < ia else eps)
    for r1 in range(n):
        for r2 in range(r1 + 1, n):
            s = 0.5 * (H[r1, r2] + H[r2, r1])
            H[r1, r2] = s
            H[r2, r1] = s
    return True


@jit
def decode_torques(
    dofs: np.ndarray,
    arm_M: np.ndarray,
    arm_J: np.ndarray,
    bias: np.ndarray,
    taubar: np.ndarray,
    P: np.ndarray,
    x: np.ndarray,
    tau: np.ndarray,
    internal: np.ndarray,
) -> float:
    """``tau_i = A_i qdd_i + J_i^T F_i + bias_i`` clipped to the limits into ``tau`` (N, m),
    the internal wrench ``P F`` into ``internal`` (N, 6); returns the peak ``|tau|/taubar``."""
    N = dofs.shape[0]
    nJ = 0
    for i in range(N):
        nJ += dofs[i]
    k = 0
    peak = 0.0
    for i in range(N):
        ni = dofs[i]
        for row in range(ni):
            acc = 0.0
            for j in range(ni):
                acc += arm_M[i, row, j] * x[k + j]
            acc2 = 0.0
            for j in range(6):
                acc2 += arm_J[i, j, row] * x[nJ + 6 * i + j]
            v = acc + acc2 + bias[i, row]
            lim = taubar[i, row]
            v = min(max(v, -lim), lim)
            tau[i, row] = v
            peak = max(peak, abs(v) / lim)
        k += ni
    m6 = 6 * N
    for row in range(m6):
        acc = 0.0
        for col in range(m6):
            acc += P[row, col] * x[nJ + col]
        internal[row // 6, row % 6] = acc
    return peak
