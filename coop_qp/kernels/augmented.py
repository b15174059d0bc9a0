"""The augmented-object controller's tick (Khatib 1988) and its closed-form allocators,
compiled.

The same equations as :class:`coop_qp.controllers.augmented_object.AugmentedObjectController`
(``object_command``, ``base_torques``, ``joint_torques``), :func:`coop_qp.arms.operational.
effector_terms` and the allocators ``alpha``, ``equal``, ``alpha_load``, ``non_squeezing``,
``min_torque`` and ``pinv``, written as loops over preallocated arrays. One difference of
method, not of result: the joint-space inertia is factored (Cholesky) and solved against,
never inverted (the reference uses Pinocchio's ``computeMinverse``); the tests compare the
torques with the reference's to 1e-9. Where the reference would take an edge-case branch or
raise (a singular ``J A^-1 J^T``, a zero effort ratio, a failed factorization), the kernel
returns a nonzero status and computes nothing more: the caller then runs the reference.
"""

from __future__ import annotations

import numpy as np

from coop_qp.kernels import jit
from coop_qp.kernels.linalg import cho_solve, chol, cross, mm, mv, spd_inverse

ALPHA, EQUAL, ALPHA_LOAD, NON_SQUEEZING, MIN_TORQUE, PINV = 0, 1, 2, 3, 4, 5
"""Allocator codes of :func:`augmented_tick`."""

OK, SINGULAR, EDGE_CASE, NOT_FINITE = 0, 1, 2, 3
"""Status codes of :func:`augmented_tick` (nonzero: run the reference instead)."""


@jit
def add_passive(
    J: np.ndarray,
    n: int,
    qd: np.ndarray,
    damping: np.ndarray,
    friction: np.ndarray,
    nu: np.ndarray,
    friction_on: bool,
    friction_velocity: float,
    Lc: np.ndarray,
    tau: np.ndarray,
) -> bool:
    """``tau[:n] += D qd`` and, with ``friction_on``, the feed-forward dry friction
    ``F tanh(qd_ref / v0)``, ``qd_ref = J^+ nu`` (least norm; :mod:`coop_qp.arms.friction`);
    False if ``J J^T`` is singular. ``Lc`` is a (6, 6) work array."""
    for a in range(n):
        tau[a] += damping[a] * qd[a]
    has_friction = False
    for a in range(n):
        if friction[a] != 0.0:
            has_friction = True
    if friction_on and has_friction:
        JJt = np.zeros((6, 6))
        for a in range(6):
            for c in range(6):
                s = 0.0
                for k in range(n):
                    s += J[a, k] * J[c, k]
                JJt[a, c] = s
        if not chol(JJt, 6, Lc):
            return False
        y = np.empty((6, 1))
        y[:, 0] = nu
        cho_solve(Lc, 6, y)
        for a in range(n):
            s = 0.0
            for k in range(6):
                s += J[k, a] * y[k, 0]
            tau[a] += friction[a] * np.tanh(s / friction_velocity)
    return True


@jit
def augmented_tick(
    dofs: np.ndarray,
    arm_M: np.ndarray,
    arm_nle: np.ndarray,
    arm_g: np.ndarray,
    arm_J: np.ndarray,
    arm_Jdot: np.ndarray,
    arm_twist: np.ndarray,
    arm_R: np.ndarray,
    arm_t: np.ndarray,
    arm_q: np.ndarray,
    arm_qd: np.ndarray,
    arm_posture: np.ndarray,
    damping: np.ndarray,
    friction: np.ndarray,
    taubar: np.ndarray,
    grasp_inv_R: np.ndarray,
    grasp_inv_t: np.ndarray,
    R: np.ndarray,
    t_obj: np.ndarray,
    point: np.ndarray,
    mass: float,
    com: np.ndarray,
    inertia: np.ndarray,
    gravity: np.ndarray,
    Rd: np.ndarray,
    td: np.ndarray,
    twd: np.ndarray,
    accd: np.ndarray,
    rot_error: np.ndarray,
    bias: np.ndarray,
    Kp: np.ndarray,
    Kd: np.ndarray,
    null_damping: float,
    posture_gain: float,
    pooled: bool,
    friction_on: bool,
    friction_velocity: float,
    allocator: int,
    length_unit: float,
    max_condition: float,
    tau: np.ndarray,
    F_o: np.ndarray,
    alpha: np.ndarray,
    error_out: np.ndarray,
) -> int:
    """One tick: fill ``tau`` (N, m) [N m], ``F_o`` (6,) and ``alpha`` (N,); return a status.

    Arm arrays are stacked and padded to the largest arm (``dofs`` (N,) joints each):
    ``arm_M`` (N, m, m) joint inertia (both triangles), ``damping``/``friction`` (N, m) the
    joints' viscous damping [N m s/rad] and dry friction [N m] (``friction_on``: compensate
    it feed-forward with ``F tanh(qd_ref / v0)``), ``arm_nle``/``arm_g`` (N, m) [N m],
    ``arm_J`` (N, 6, m) hand Jacobians, ``arm_Jdot`` (N, 6) hand classical accelerations at
    qdd = 0, ``arm_twist`` (N, 6) hand twists, ``arm_R``/``arm_t`` hand placements (world
    axes). ``grasp_inv_R/t`` (N, 3, 3)/(N, 3): each grasp's inverse. ``R, t_obj``: the object
    pose from arm 0; ``Rd, td, twd, accd`` the reference; ``rot_error = log3(R_d R^T)``;
    ``bias`` (6,) the integral action added to ``F*`` [m/s^2; rad/s^2]
    (:class:`coop_qp.controllers.augmented_object.ObjectIntegral`); ``error_out`` (6,)
    receives the object error ``[p_d - p; log3(R_d R^T)]`` [m; rad] that it integrates.
    """
    N = dofs.shape[0]
    m = arm_M.shape[1]
    # -- inputs finite (the reference raises StateError otherwise) -------------------------
    for i in range(N):
        for j in range(dofs[i]):
            if not (np.isfinite(arm_q[i, j]) and np.isfinite(arm_qd[i, j])):
                return NOT_FINITE

    # -- object state and F* at the operational point (object_command) --------------------
    w = arm_twist[0, 3:6].copy()
    v_obj = arm_twist[0, 0:3] + cross(w, t_obj - arm_t[0])
    rc = mv(R, point)
    p = t_obj + rc
    nu = np.empty(6)
    nu[0:3] = v_obj + cross(w, rc)
    nu[3:6] = w
    rcd = mv(Rd, point)
    wd = twd[3:6].copy()
    dwd = accd[3:6].copy()
    nu_d = np.empty(6)
    nu_d[0:3] = twd[0:3] + cross(wd, rcd)
    nu_d[3:6] = wd
    a_d = np.empty(6)
    a_d[0:3] = accd[0:3] + cross(dwd, rcd) + cross(wd, cross(wd, rcd))
    a_d[3:6] = dwd
    error = np.empty(6)
    error[0:3] = td + rcd - p
    error[3:6] = rot_error
    F_star = a_d + Kd * (nu_d - nu) + Kp * error + bias
    error_out[:] = error

    # -- each arm's terms at the point (shift_to_point, effector_terms) --------------------
    Jp = np.zeros((N, 6, m))
    Lam = np.zeros((N, 6, 6))
    mu = np.zeros((N, 6))
    pg = np.zeros((N, 6))
    Jbar = np.zeros((N, m, 6))
    L = np.zeros((m, m))
    Lc = np.zeros((6, 6))
    X = np.zeros((m, 6))
    bb = np.zeros((m, 1))
    for i in range(N):
        n = dofs[i]
        pih = mv(grasp_inv_R[i], point) + grasp_inv_t[i]
        r = mv(arm_R[i], pih)
        wi = arm_twist[i, 3:6]
        for j in range(n):
            Jp[i, 3, j] = arm_J[i, 3, j]
            Jp[i, 4, j] = arm_J[i, 4, j]
            Jp[i, 5, j] = arm_J[i, 5, j]
            Jp[i, 0, j] = arm_J[i, 0, j] - (r[1] * arm_J[i, 5, j] - r[2] * arm_J[i, 4, j])
            Jp[i, 1, j] = arm_J[i, 1, j] - (r[2] * arm_J[i, 3, j] - r[0] * arm_J[i, 5, j])
            Jp[i, 2, j] = arm_J[i, 2, j] - (r[0] * arm_J[i, 4, j] - r[1] * arm_J[i, 3, j])
        jd = np.empty(6)
        jd[0:3] = arm_Jdot[i, 0:3] - cross(r, arm_Jdot[i, 3:6]) + cross(wi, cross(wi, r))
        jd[3:6] = arm_Jdot[i, 3:6]
        if not chol(arm_M[i], n, L):
            return SINGULAR
        # X = A^-1 J^T (n, 6); Lambda^-1 = J A^-1 J^T.
        for a in range(n):
            for c in range(6):
                X[a, c] = Jp[i, c, a]
        cho_solve(L, n, X[:n])
        Li = np.zeros((6, 6))
        for a in range(6):
            for c in range(6):
                s = 0.0
                for k in range(n):
                    s += Jp[i, a, k] * X[k, c]
                Li[a, c] = s
        for a in range(6):
            for c in range(a):
                s = 0.5 * (Li[a, c] + Li[c, a])
                Li[a, c] = s
                Li[c, a] = s
        if not spd_inverse(Li, 6, Lc, max_condition, Lam[i]):
            return SINGULAR
        # Jbar = A^-1 J^T Lambda
        for a in range(n):
            for c in range(6):
                s = 0.0
                for k in range(6):
                    s += X[a, k] * Lam[i, k, c]
                Jbar[i, a, c] = s
        for a in range(n):
            bb[a, 0] = arm_nle[i, a] - arm_g[i, a]
        cho_solve(L, n, bb[:n])
        tmp = np.empty(6)
        for a in range(6):
            s = 0.0
            for k in range(n):
                s += Jp[i, a, k] * bb[k, 0]
            tmp[a] = s - jd[a]
        for a in range(6):
            s = 0.0
            for k in range(6):
                s += Lam[i, a, k] * tmp[k]
            mu[i, a] = s
            s = 0.0
            for k in range(n):
                s += Jbar[i, k, a] * arm_g[i, k]
            pg[i, a] = s

    # -- the object's terms and the augmented object (object_terms, Lemma 2) --------------
    I_w = mm(mm(R, inertia), R.T)
    cc = mv(R, com - point)  # operational point -> centre of mass
    Ll = np.empty((6, 6))
    C = np.array([[0.0, -cc[2], cc[1]], [cc[2], 0.0, -cc[0]], [-cc[1], cc[0], 0.0]])
    Ll[0:3, 0:3] = mass * np.eye(3)
    Ll[0:3, 3:6] = -mass * C
    Ll[3:6, 0:3] = mass * C
    Ll[3:6, 3:6] = I_w - mass * mm(C, C)
    centripetal = mass * cross(w, cross(w, cc))
    mu_l = np.empty(6)
    mu_l[0:3] = centripetal
    mu_l[3:6] = cross(w, mv(I_w, w)) + cross(cc, centripetal)
    weight = mass * gravity
    p_l = np.empty(6)
    p_l[0:3] = -weight
    p_l[3:6] = -cross(cc, weight)
    Ls = Ll.copy()
    mus = mu_l.copy()
    ps = p_l.copy()
    for i in range(N):
        Ls += Lam[i]
        mus += mu[i]
        ps += pg[i]
    F_o[:] = mv(Ls, F_star) + mus + (ps if pooled else p_l)
    load = mv(Ll, F_star) + mu_l + p_l
    own = np.zeros((N, 6))
    for i in range(N):
        own[i] = mv(Lam[i], F_star) + mu[i]
        if pooled:
            own[i] += pg[i]

    # -- base torques (base_torques: own gravity, null space, damping) -------------------
    base = np.zeros((N, m))
    for i in range(N):
        n = dofs[i]
        if not pooled:
            for a in range(n):
                s = 0.0
                for k in range(6):
                    s += Jp[i, k, a] * pg[i, k]
                base[i, a] = s
        if n > 6:
            tau0 = np.empty(n)
            for a in range(n):
                tau0[a] = (
                    -null_damping * arm_qd[i, a]
                    + arm_g[i, a]
                    + posture_gain * (arm_posture[i, a] - arm_q[i, a])
                )
            z = np.zeros(6)  # Jbar^T tau0
            for k in range(6):
                s = 0.0
                for a in range(n):
                    s += Jbar[i, a, k] * tau0[a]
                z[k] = s
            for a in range(n):
                s = 0.0
                for k in range(6):
                    s += Jp[i, k, a] * z[k]
                base[i, a] += tau0[a] - s
        if not add_passive(
            Jp[i], n, arm_qd[i], damping[i], friction[i], nu_d, friction_on,
            friction_velocity, Lc, base[i],
        ):  # fmt: skip
            return SINGULAR

    # -- the allocation ------------------------------------------------------------------
    pts = arm_t
    wr = np.zeros((N, 6))
    if allocator == ALPHA or allocator == ALPHA_LOAD:  # noqa: SIM109 - numba
        Fa = F_o if allocator == ALPHA else load
        rmin = np.inf
        rmax = 0.0
        rr = np.empty(N)
        for i in range(N):
            ri = 0.0
            for a in range(dofs[i]):
                s = 0.0
                for k in range(6):
                    s += Jp[i, k, a] * Fa[k]
                v = abs(s) / taubar[i, a]
                if v > ri or v != v:
                    ri = v
            rr[i] = ri
            rmin = min(rmin, ri)
            rmax = max(rmax, ri)
        if not (rmin > 0.0 and rmax < np.inf):
            return EDGE_CASE
        total = 0.0
        for i in range(N):
            total += 1.0 / rr[i]
        for i in range(N):
            alpha[i] = (1.0 / rr[i]) / total
            if allocator == ALPHA:
                wr[i] = alpha[i] * F_o
            else:
                wr[i] = own[i] + alpha[i] * load
    elif allocator == EQUAL:
        for i in range(N):
            alpha[i] = 1.0 / N
            wr[i] = alpha[i] * F_o
    elif allocator == NON_SQUEEZING:
        cen = np.zeros(3)
        for i in range(N):
            cen += pts[i]
        cen /= N
        rel = pts - cen
        kappa = 0.0
        for i in range(N):
            kappa += rel[i, 0] ** 2 + rel[i, 1] ** 2 + rel[i, 2] ** 2
        kappa = max(kappa / N, 1e-12)
        Js = np.zeros((3, 3))
        for i in range(N):
            r0, r1, r2 = rel[i, 0], rel[i, 1], rel[i, 2]
            S = np.array([[0.0, -r2, r1], [r2, 0.0, -r0], [-r1, r0, 0.0]])
            Js += (1.0 / N) * kappa * np.eye(3) - (1.0 / N) * mm(S, S)
        Js_inv = np.linalg.inv(Js)
        f = load[0:3]
        nc = mv(Js_inv, load[3:6] + cross(p - cen, f))
        for i in range(N):
            sf = f / N - cross(rel[i], nc) / N
            sn = kappa / N * nc
            wr[i, 0:3] = own[i, 0:3] + sf
            wr[i, 3:6] = own[i, 3:6] + sn + cross(pts[i] - p, sf)
    elif allocator == PINV:
        cen = np.zeros(3)
        for i in range(N):
            cen += pts[i]
        cen /= N
        Fl = load.copy()
        Fl[3:6] += cross(p - cen, load[0:3])
        Fl[3:6] /= length_unit
        W = np.zeros((6, 6 * N))
        for i in range(N):
            rho = pts[i] / length_unit - cen / length_unit
            for a in range(6):
                W[a, 6 * i + a] = 1.0
            W[3, 6 * i + 1] = -rho[2]
            W[3, 6 * i + 2] = rho[1]
            W[4, 6 * i + 0] = rho[2]
            W[4, 6 * i + 2] = -rho[0]
            W[5, 6 * i + 0] = -rho[1]
            W[5, 6 * i + 1] = rho[0]
        WWt = mm(W, W.T)
        if not chol(WWt, 6, Lc):
            return SINGULAR
        y = np.empty((6, 1))
        y[:, 0] = Fl
        cho_solve(Lc, 6, y)
        Fc = mv(W.T, y[:, 0])
        for i in range(N):
            sf = Fc[6 * i : 6 * i + 3].copy()
            sn = Fc[6 * i + 3 : 6 * i + 6] * length_unit
            wr[i, 0:3] = own[i, 0:3] + sf
            wr[i, 3:6] = own[i, 3:6] + sn + cross(pts[i] - p, sf)
    elif allocator == MIN_TORQUE:
        comp = np.zeros((N, 6, 7))
        for i in range(N):
            n = dofs[i]
            WJt = np.empty((n, 6))
            for a in range(n):
                for k in range(6):
                    WJt[a, k] = Jp[i, k, a] / taubar[i, a]
            Mi = mm(WJt.T, WJt)
            rhs = np.zeros((6, 7))
            for k in range(6):
                rhs[k, k] = 1.0
                s = 0.0
                for a in range(n):
                    s += WJt[a, k] * (base[i, a] / taubar[i, a])
                rhs[k, 6] = s
            if not chol(Mi, 6, Lc):
                return SINGULAR
            cho_solve(Lc, 6, rhs)
            comp[i] = rhs
        tot = np.zeros((6, 7))
        for i in range(N):
            tot += comp[i]
        if not chol(tot[:, 0:6].copy(), 6, Lc):
            return SINGULAR
        lam = np.empty((6, 1))
        lam[:, 0] = F_o + tot[:, 6]
        cho_solve(Lc, 6, lam)
        for i in range(N):
            wr[i] = mv(comp[i, :, 0:6], lam[:, 0]) - comp[i, :, 6]
    else:
        return EDGE_CASE

    # -- joint torques, eq. (54) ----------------------------------------------------------
    for i in range(N):
        for a in range(dofs[i]):
            s = 0.0
            for k in range(6):
                s += Jp[i, k, a] * wr[i, k]
            tau[i, a] = s + base[i, a]
    return OK
