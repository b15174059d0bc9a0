"""A linear-in-parameters model of the object, in the Slotine-Li form.

Parameters: the standard 10 inertial parameters
``theta = [m, m c_x, m c_y, m c_z, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]`` [kg, kg m, kg m^2] about
the object frame origin, object axes (Pinocchio's ``Inertia.toDynamicParameters``, the
same as :meth:`InertialParameters.as_vector`). They are constant, and the object's
dynamics are linear in them. The paper's appendix uses 16 (``m``, ``m rho``, ``I`` and the
products ``xi = -m [rho x]^2`` separately), but ``I`` and ``xi`` only ever appear as the
sum ``I - m [rho x]^2``, the inertia about grasp point 1: the 10 standard parameters are the
same model without the redundancy.

Body frame ``B``: object axes at the object origin. With body twist ``nu_b = [v; w]`` and a
constant spatial inertia ``M_b(theta)``, Newton-Euler reads ``M_b nudot_b + nu_b x* M_b nu_b``.
The Coriolis matrix of Niemeyer and Slotine (1991),

    ``C_b(nu) = 1/2 [ (nu x*) M_b + M_b (nu x) + B(M_b nu) ]``,  ``B(h) nu := nu x* h``,

has ``C_b(nu) nu = nu x* M_b nu`` and is skew-symmetric, so ``dM/dt - 2C`` is skew in any
coordinates obtained from these by a velocity map (Slotine-Li, "On the adaptive control of
robot manipulators", 1987). At grasp point 1 with world-aligned axes, ``nu_1 = [v_1; w]`` and
``nu_b = G nu_1`` with ``G = X_R^T S(r)`` (``S`` the twist shift from ``p_1`` to the origin,
``r = o - p_1``), so ``H_o = G^T M_b G`` and ``C_o = G^T (C_b G + M_b Gdot)``, and

    ``Y(z, nu, nu_r, a_r) theta = H_o a_r + C_o nu_r + g_o
                                = G^T [M_b (a_rb - g_b) + C_b nu_rb]``

with ``nu_rb = G nu_r``, ``a_rb = G a_r + Gdot nu_r``, ``g_b = [R^T g; 0]``. For
``nu_r = nu`` and ``a_r`` the classical acceleration of ``p_1``, ``Y theta`` is the wrench at
``p_1`` that moves the object (:func:`coop_qp.models.rigid_object.object_terms`, tested).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.linalg import lapack

from coop_qp.models.rigid_object import GRAVITY
from coop_qp.spatial import cross, skew

_potrf = lapack.dpotrf
N_PARAMETERS = 10
PARAMETER_NAMES = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")


def inertia_regressor(x: np.ndarray) -> np.ndarray:
    """``Phi(x)`` (6, 10) with ``M_b(theta) x = Phi(x) theta``, ``x = [v; w]`` (body frame).

    ``M_b x = [m v + w x h; h x v + I_o w]`` with ``h = m c``, ``I_o`` about the origin and
    ``I = [[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]]`` (Pinocchio's order).
    """
    vx, vy, vz, wx, wy, wz = x
    return np.array(
        [
            [vx, 0.0, -wz, wy, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [vy, wz, 0.0, -wx, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [vz, -wy, wx, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, vz, -vy, wx, wy, 0.0, wz, 0.0, 0.0],
            [0.0, -vz, 0.0, vx, 0.0, wx, wy, 0.0, wz, 0.0],
            [0.0, vy, -vx, 0.0, 0.0, 0.0, 0.0, wx, wy, wz],
        ]
    )


def force_cross(nu: np.ndarray) -> np.ndarray:
    """``[nu x*]`` (6, 6): acts on wrenches ``[f; n]``, ``nu x* F = [w x f; v x f + w x n]``."""
    vx, vy, vz, wx, wy, wz = nu
    return np.array(
        [
            [0.0, -wz, wy, 0.0, 0.0, 0.0],
            [wz, 0.0, -wx, 0.0, 0.0, 0.0],
            [-wy, wx, 0.0, 0.0, 0.0, 0.0],
            [0.0, -vz, vy, 0.0, -wz, wy],
            [vz, 0.0, -vx, wz, 0.0, -wx],
            [-vy, vx, 0.0, -wy, wx, 0.0],
        ]
    )


def motion_cross(nu: np.ndarray, m: np.ndarray) -> np.ndarray:
    """``nu x m`` for twists: ``[w x m_v + v x m_w; w x m_w]``."""
    v, w = nu[:3], nu[3:]
    return np.concatenate([cross(w, m[:3]) + cross(v, m[3:]), cross(w, m[3:])])


def body_regressor(nu: np.ndarray, nu_r: np.ndarray, a_r: np.ndarray) -> np.ndarray:
    """``Y_b`` (6, 10): ``Y_b theta = M_b a_r + C_b(nu) nu_r`` (Niemeyer-Slotine ``C_b``, body).

    Args:
        nu: the body twist [m/s; rad/s] (body axes, at the object origin).
        nu_r: a reference body twist.
        a_r: a reference body acceleration (gravity included by the caller if wanted).
    """
    # M_b a_r + 1/2 M_b (nu x nu_r) share one Phi (Phi is linear in its argument).
    Y = inertia_regressor(a_r + 0.5 * motion_cross(nu, nu_r))
    Y += 0.5 * (
        force_cross(nu) @ inertia_regressor(nu_r) + force_cross(nu_r) @ inertia_regressor(nu)
    )
    return Y


def object_regressor(
    rotation: npt.ArrayLike,
    r: npt.ArrayLike,
    nu: npt.ArrayLike,
    nu_r: npt.ArrayLike,
    a_r: npt.ArrayLike,
    gravity: npt.ArrayLike = GRAVITY,
) -> np.ndarray:
    """``Y`` (6, 10) at an object point p, world axes: ``Y theta = H_o a_r + C_o nu_r + g_o``.

    Args:
        rotation: the object frame's rotation ``R`` (3, 3), world.
        r: from ``p`` to the object frame origin [m], world axes.
        nu: the object's twist at ``p`` ``[v_p; w]`` [m/s; rad/s], world axes.
        nu_r: reference twist at ``p`` (Slotine-Li ``zd_r``).
        a_r: its time derivative [m/s^2; rad/s^2] (``nu_r = nu``: the classical
            acceleration of ``p``).
        gravity: [m/s^2], world; zeros for the inertial part alone.

    Returns:
        ``Y`` such that ``Y @ theta`` [N; N m] is the wrench about ``p``, world axes.
    """
    R = np.asarray(rotation, dtype=float)
    r = np.asarray(r, dtype=float)
    nu = np.asarray(nu, dtype=float)
    nu_r = np.asarray(nu_r, dtype=float)
    a_r = np.asarray(a_r, dtype=float)
    w, w_r = nu[3:], nu_r[3:]
    Rt = R.T
    # S(r): twist at p -> twist at the origin (world axes); then body axes.
    v_ro = nu_r[:3] + cross(w_r, r)
    nu_b = np.concatenate([Rt @ (nu[:3] + cross(w, r)), Rt @ w])
    nu_rb = np.concatenate([Rt @ v_ro, Rt @ w_r])
    # a_rb = G a_r + Gdot nu_r (derivation in the module docstring), gravity as -g.
    a_o = a_r[:3] + cross(a_r[3:], r) - cross(w, v_ro) + cross(w_r, cross(w, r))
    a_o = a_o - np.asarray(gravity, dtype=float)
    a_rb = np.concatenate([Rt @ a_o, Rt @ (a_r[3:] - cross(w, w_r))])
    Yb = body_regressor(nu_b, nu_rb, a_rb)
    # G^T = S(r)^T X_R: rotate to world axes, then move the moment from the origin to p.
    Y = np.empty_like(Yb)
    Y[:3] = R @ Yb[:3]
    Y[3:] = R @ Yb[3:] + skew(r) @ Y[:3]
    return Y


def inertial_from_parameters(theta: npt.ArrayLike) -> tuple[float, np.ndarray, np.ndarray]:
    """``(mass [kg], com [m], inertia about the com [kg m^2])``, object frame, from ``theta``.

    No physical-consistency check (an estimate may not be a rigid body); see
    :func:`is_physically_consistent`.
    """
    theta = np.asarray(theta, dtype=float)
    m = float(theta[0])
    com = theta[1:4] / m if m != 0 else np.zeros(3)
    Ixx, Ixy, Iyy, Ixz, Iyz, Izz = theta[4:]
    I_o = np.array([[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]])
    C = skew(com)
    return m, com, I_o + m * C @ C  # I_c = I_o + m [c x]^2 (parallel axes)


RELATIVE_TOLERANCE = 1e-9
"""Default tolerance of :func:`is_physically_consistent`, relative to the pseudo-inertia's
largest eigenvalue: a projection that clips an eigenvalue to exactly 0 leaves round-off of
1e-16 of that size, which a zero tolerance called inconsistent on half of the ticks."""


@dataclass(frozen=True)
class DensitySupport:
    """Where the object's mass may lie, as linear conditions on its pseudo-inertia ``J``:
    ``tr(J Q_k) >= b_k`` (Wensing, Kim and Slotine, "Linear matrix inequalities for
    physically consistent inertial parameter identification: a statistical perspective on
    the mass distribution", RA-L 2018: a density supported where the quadric
    ``[x; 1]^T Q [x; 1] >= 0`` holds has ``tr(J Q) = int [x;1]^T Q [x;1] rho dV >= 0``).

    With ``J >= 0`` these make a convex set that holds every body of the declared extent;
    :func:`box_support` builds it. Object frame, about its origin.

    Attributes:
        matrices: (K, 4, 4) symmetric ``Q_k`` [m^-2 .. 1: as built].
        offsets: (K,) ``b_k`` [kg .. kg m^2].
        names: (K,) what each condition says (for messages).
    """

    matrices: np.ndarray
    offsets: np.ndarray
    names: tuple[str, ...]

    def values(self, J: np.ndarray) -> np.ndarray:
        """(K,) ``tr(J Q_k) - b_k`` (>= 0 inside the set)."""
        return np.einsum("kij,ij->k", self.matrices, J) - self.offsets


def box_support(
    half_extents: npt.ArrayLike,
    semi_axes: npt.ArrayLike | None = None,
    mass_max: float | None = None,
) -> DensitySupport:
    """The conditions of a mass inside the box ``|x_j| <= a_j`` (object frame, centred on
    its origin), optionally inside the ellipsoid ``sum (x_j / s_j)^2 <= 1`` too, and of a
    total mass at most ``mass_max`` [kg].

    Box: one degenerate quadric per axis, ``a_j^2 - x_j^2 >= 0``: ``m a_j^2 - Sigma_jj >= 0``.
    Every density inside the box meets these (necessary, not sufficient, conditions); with
    ``J >= 0`` they keep the centre of mass in the box (``h_j^2 <= m Sigma_jj <= m^2 a_j^2``,
    Cauchy-Schwarz on the 2x2 minor) and each second moment ``Sigma_jj`` within the box's
    ``m a_j^2``. Ellipsoid (Wensing, Kim and Slotine 2018): ``Q = diag(-1/s^2, 1)``.
    Mass: ``-m >= -mass_max``.

    Args:
        half_extents: (3,) ``a`` [m] (half the box's edge lengths).
        semi_axes: (3,) ``s`` [m] of a declared bounding ellipsoid, or None.
        mass_max: [kg] the largest mass, or None (unbounded).
    """
    a = np.asarray(half_extents, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise ValueError(f"half_extents must be 3 positive lengths [m], got {a!r}.")
    mats, offs, names = [], [], []
    for j in range(3):
        Q = np.zeros((4, 4))
        Q[j, j], Q[3, 3] = -1.0, a[j] ** 2
        mats.append(Q)
        offs.append(0.0)
        names.append(f"mass within |{'xyz'[j]}| <= {a[j]:g} m")
    if semi_axes is not None:
        sa = np.asarray(semi_axes, dtype=float)
        if sa.shape != (3,) or not np.all(np.isfinite(sa)) or np.any(sa <= 0):
            raise ValueError(f"semi_axes must be 3 positive lengths [m], got {sa!r}.")
        mats.append(np.diag([*(-1.0 / sa**2), 1.0]))
        offs.append(0.0)
        names.append(f"mass within the ellipsoid of semi-axes {sa.tolist()} m")
    if mass_max is not None:
        if not (np.isfinite(mass_max) and mass_max > 0):
            raise ValueError(f"mass_max must be a positive mass [kg], got {mass_max!r}.")
        mats.append(np.diag([0.0, 0.0, 0.0, -1.0]))
        offs.append(-float(mass_max))
        names.append(f"mass <= {mass_max:g} kg")
    return DensitySupport(np.array(mats), np.array(offs), tuple(names))


def is_physically_consistent(
    theta: npt.ArrayLike, tolerance: float | None = None, support: DensitySupport | None = None
) -> bool:
    """True if ``theta`` is a rigid body: positive mass and a positive semidefinite
    pseudo-inertia ``[[Sigma, h], [h^T, m]]``, ``Sigma = tr(I_o)/2 I - I_o`` (Wensing et al.,
    "Linear matrix inequalities for physically consistent inertial parameter identification",
    RA-L 2017); with ``support``, also one whose mass lies there (:class:`DensitySupport`).

    Args:
        theta: the ten inertial parameters (``InertialParameters.as_vector()``).
        tolerance: the most negative eigenvalue accepted [kg m^2]; by default
            :data:`RELATIVE_TOLERANCE` times the largest eigenvalue's size. The support's
            conditions get :data:`RELATIVE_TOLERANCE` of their terms' size.
        support: where the mass may lie, or None (any rigid body).
    """
    theta = np.asarray(theta, dtype=float)
    if not np.all(np.isfinite(theta)) or theta[0] <= 0:
        return False
    J = pseudo_inertia(theta)
    eig = np.linalg.eigvalsh(J)
    if tolerance is None:
        tolerance = RELATIVE_TOLERANCE * float(np.max(np.abs(eig)))
    if eig[0] < -tolerance:
        return False
    if support is None:
        return True
    scale = np.einsum("kij,ij->k", np.abs(support.matrices), np.abs(J)) + np.abs(support.offsets)
    return bool(np.all(support.values(J) >= -RELATIVE_TOLERANCE * scale))


def pseudo_inertia(theta: npt.ArrayLike) -> np.ndarray:
    """The 4x4 pseudo-inertia ``J = [[Sigma, h], [h^T, m]]`` of ``theta`` (linear in it), with
    ``Sigma = tr(I_o)/2 I - I_o`` the second moment of the mass about the origin [kg m^2]."""
    theta = np.asarray(theta, dtype=float)
    Ixx, Ixy, Iyy, Ixz, Iyz, Izz = theta[4:]
    I_o = np.array([[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]])
    J = np.empty((4, 4))
    J[:3, :3] = 0.5 * np.trace(I_o) * np.eye(3) - I_o
    J[:3, 3] = J[3, :3] = theta[1:4]
    J[3, 3] = theta[0]
    return J


def parameters_from_pseudo_inertia(J: npt.ArrayLike) -> np.ndarray:
    """Inverse of :func:`pseudo_inertia`: ``theta`` (10,) of a symmetric 4x4 ``J``."""
    J = np.asarray(J, dtype=float)
    S = 0.5 * (J[:3, :3] + J[:3, :3].T)
    I_o = np.trace(S) * np.eye(3) - S
    h = 0.5 * (J[:3, 3] + J[3, :3])
    return np.array([J[3, 3], *h, I_o[0, 0], I_o[0, 1], I_o[1, 1], I_o[0, 2], I_o[1, 2], I_o[2, 2]])


PROJECTION_ITERATIONS = 50
"""Most Newton steps of :meth:`ConsistentProjection.project` with a support (it stops when
the conditions hold to :data:`RELATIVE_TOLERANCE`, typically in a few)."""


class ConsistentProjection:
    """Adaptation metric and projection onto the physically consistent parameters.

    The set ``{theta : J(theta) >= 0}`` (pseudo-inertia positive semidefinite: the
    parameters of some distribution of non-negative mass, Wensing et al. 2017) is a convex
    cone that holds every rigid body. With the scaled pseudo-inertia
    ``J_l = D J D``, ``D = diag(1/l, 1/l, 1/l, 1)`` (``l`` [m] a length that balances the
    units), the adaptation metric is ``|theta|_Gamma^-1^2 = |J_l(theta)|_F^2 / gamma``,
    i.e. ``Gamma = gamma (L^T L)^-1`` with ``L`` the linear map ``theta -> J_l`` (Frobenius).
    In that metric the orthogonal projection onto the cone is exact and cheap: clip the
    negative eigenvalues of ``J_l``. An orthogonal projection onto a convex set that holds
    the truth cannot increase ``theta_tilde^T Gamma^-1 theta_tilde``, so the Lyapunov
    argument of the adaptive law survives it.

    With a ``support`` (:class:`DensitySupport`: the mass inside the object's box, a
    declared ellipsoid, a largest mass) the set is the cone cut by the half-spaces
    ``tr(J Q_k) >= b_k``, still convex and still holding the truth, and the projection
    ``min |X - J_l|_F`` over it is ``X = clip(J_l + sum lambda_k Q_k,l)`` with the
    multipliers ``lambda >= 0`` of the dual, found by projected semismooth Newton steps
    (:data:`PROJECTION_ITERATIONS` at most); a last convex step towards a point
    mass at the origin (inside every support) makes the conditions hold exactly.

    ``Gamma`` is block diagonal: ``gamma`` for ``m``, ``gamma l^2 / 2`` for each ``m c_j``,
    and ``gamma l^4`` times ``(M^T M)^-1`` for the inertia (``M`` maps ``I_o`` to ``Sigma``;
    4x along the trace, 1/2 on the products of inertia).

    Args:
        gamma: adaptation gain of the mass [kg^2/J].
        length: ``l`` [m].
        support: where the mass may lie, or None (any rigid body).
    """

    def __init__(self, gamma: float, length: float, support: DensitySupport | None = None) -> None:
        if gamma < 0 or length <= 0:
            raise ValueError(
                f"gamma must be >= 0 and length > 0, got gamma = {gamma}, length = {length} m."
            )
        self.gamma = float(gamma)
        self.length = float(length)
        self.support = support
        self._d = np.array([1 / length] * 3 + [1.0])
        L = np.array([self.scaled(e).reshape(-1) for e in np.eye(N_PARAMETERS)]).T
        self.metric = L.T @ L  # Gamma^-1 * gamma
        self.gain = self.gamma * np.linalg.inv(self.metric)  # Gamma (10, 10)
        if support is not None:
            inv = 1.0 / self._d
            # tr(J Q) = tr(J_l Q_l) with Q_l = D^-1 Q D^-1.
            self._Q = inv[None, :, None] * support.matrices * inv[None, None, :]

    def scaled(self, theta: npt.ArrayLike) -> np.ndarray:
        """``J_l = D J(theta) D`` (4, 4)."""
        return self._d[:, None] * pseudo_inertia(theta) * self._d[None, :]

    def project(self, theta: npt.ArrayLike) -> np.ndarray:
        """The nearest physically consistent ``theta`` in the adaptation metric."""
        J = pseudo_inertia(theta)
        inside = self.support is None or bool(np.all(self.support.values(J) >= 0.0))
        if inside and _potrf(J)[1] == 0:  # positive definite (so is D J D): a rigid body
            return np.asarray(theta, dtype=float).copy()
        Jl = self._d[:, None] * J * self._d[None, :]
        X = _clip(Jl) if self.support is None else self._project_support(Jl)
        return parameters_from_pseudo_inertia(X / self._d[:, None] / self._d[None, :])

    def _project_support(self, Y: np.ndarray) -> np.ndarray:
        """``argmin |X - Y|_F`` over ``X >= 0``, ``tr(X Q_k,l) >= b_k`` (class docstring).

        The dual: minimize ``phi(lambda) = |clip(Y + sum lambda_k Q_k)|^2 / 2 - b^T lambda``
        over ``lambda >= 0`` (convex; its gradient is the conditions' values ``c``), by
        projected semismooth Newton steps with a backtracking line search; the Hessian
        ``Q^T Dclip Q`` uses the derivative of the eigenvalue clip (Loewner's divided
        differences of ``max(e, 0)``).
        """
        assert self.support is not None
        Q, b = self._Q, self.support.offsets
        scale = float(np.max(np.abs(Y))) + float(np.max(np.abs(b)) if b.size else 0.0)
        tol = RELATIVE_TOLERANCE * max(scale, 1e-12)
        K = len(b)
        lam = np.zeros(K)

        def at(lam: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
            eig, V = np.linalg.eigh(Y + np.einsum("k,kij->ij", lam, Q))
            X = (V * np.maximum(eig, 0.0)) @ V.T
            return X, eig, V, 0.5 * float(np.sum(X * X)) - float(b @ lam)

        X, eig, V, phi = at(lam)
        for _ in range(PROJECTION_ITERATIONS):
            c = np.einsum("kij,ij->k", Q, X) - b
            if np.all(c >= -tol) and np.all(lam * np.abs(c) <= tol * (1.0 + lam)):
                break
            free = (lam > 0.0) | (c < 0.0)
            pos = np.maximum(eig, 0.0)
            de = eig[:, None] - eig[None, :]
            same = np.abs(de) < 1e-14 * max(1.0, float(np.max(np.abs(eig))))
            omega = np.where(
                same,
                (eig[:, None] > 0.0).astype(float),
                (pos[:, None] - pos[None, :]) / np.where(same, 1.0, de),
            )
            Qv = np.einsum("ai,kab,bj->kij", V, Q, V)  # V^T Q_k V
            H = np.einsum("kij,ij,lij->kl", Qv, omega, Qv)
            d = np.zeros(K)
            f = np.flatnonzero(free)
            Hf = H[np.ix_(f, f)] + 1e-12 * max(1.0, float(np.trace(H))) * np.eye(f.size)
            d[f] = np.linalg.solve(Hf, -c[f])
            step = 1.0
            for _ in range(30):  # Armijo on the projected arc
                trial = np.maximum(lam + step * d, 0.0)
                Xt, et, Vt, phit = at(trial)
                if phit <= phi + 1e-4 * float(c @ (trial - lam)) + 1e-15 * max(abs(phi), 1.0):
                    break
                step *= 0.5
            lam, X, eig, V, phi = trial, Xt, et, Vt, phit
        # A point mass at the origin satisfies every condition strictly (m0 inside any mass
        # bound); the shortest convex step towards it makes the residual violations vanish.
        g = np.einsum("kij,ij->k", Q, X) - b
        if np.any(g < 0.0):
            m0 = max(float(X[3, 3]), 1e-9)
            cap = -b[b < 0]  # mass bounds: b = -m_max
            if cap.size:
                m0 = min(m0, 0.5 * float(np.min(cap)))
            X0 = np.zeros((4, 4))
            X0[3, 3] = m0
            g0 = np.einsum("kij,ij->k", Q, X0) - b
            bad = g < 0.0
            t = float(np.max(-g[bad] / (g0[bad] - g[bad])))
            X = (1.0 - t) * X + t * X0
        return X


def _clip(Y: np.ndarray) -> np.ndarray:
    """The nearest positive semidefinite matrix to the symmetric ``Y`` (Frobenius)."""
    eig, V = np.linalg.eigh(Y)
    return (V * np.maximum(eig, 0.0)) @ V.T
