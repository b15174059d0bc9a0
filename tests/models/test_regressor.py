"""The object's linear-in-parameters regressor, its Slotine-Li structure, and the projection."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import minimize

from coop_qp.models.regressor import (
    ConsistentProjection,
    body_regressor,
    box_support,
    inertial_from_parameters,
    is_physically_consistent,
    object_regressor,
    parameters_from_pseudo_inertia,
    pseudo_inertia,
)
from coop_qp.models.rigid_object import GRAVITY, InertialParameters, box_inertia, object_terms


def _random_body(rng: np.random.Generator) -> InertialParameters:
    m = rng.uniform(0.5, 5.0)
    size = rng.uniform(0.05, 0.4, 3)
    R = pin.exp3(rng.normal(size=3))
    return InertialParameters(m, rng.normal(0.0, 0.05, 3), R @ box_inertia(m, size) @ R.T)


def _random_pose(rng: np.random.Generator) -> pin.SE3:
    return pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3))


def test_regressor_matches_object_terms(rng: np.random.Generator) -> None:
    """Y(z, nu, nu, a) theta = Lambda a + mu + p of object_terms at the same point."""
    for _ in range(10):
        body = _random_body(rng)
        pose = _random_pose(rng)
        point = rng.normal(0.0, 0.2, 3)  # object frame
        nu, a = rng.normal(size=6), rng.normal(size=6)
        r = pose.translation - pose.act(point)
        Y = object_regressor(pose.rotation, r, nu, nu, a)
        ref = object_terms(body, pose, nu[3:], point)
        np.testing.assert_allclose(
            Y @ body.as_vector(), ref.Lambda @ a + ref.mu + ref.p, atol=1e-10
        )


def test_body_regressor_matches_pinocchio_rnea(rng: np.random.Generator) -> None:
    """Y_b(nu, nu, a - g) theta is the free-flyer joint wrench of Pinocchio's rnea."""
    for _ in range(10):
        body = _random_body(rng)
        model = pin.Model()
        j = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "object")
        model.appendBodyToJoint(
            j, pin.Inertia(body.mass, body.com, body.inertia), pin.SE3.Identity()
        )
        data = model.createData()
        pose = _random_pose(rng)
        quat = pin.Quaternion(pose.rotation)
        q = np.r_[pose.translation, quat.x, quat.y, quat.z, quat.w]
        v, a = rng.normal(size=6), rng.normal(size=6)
        g_body = np.r_[pose.rotation.T @ GRAVITY, np.zeros(3)]
        expected = pin.rnea(model, data, q, v, a)
        np.testing.assert_allclose(
            body_regressor(v, v, a - g_body) @ body.as_vector(), expected, atol=1e-10
        )
        # ... and with nu_r = nu it is Pinocchio's body regressor.
        np.testing.assert_allclose(
            body_regressor(v, v, a), pin.bodyRegressor(pin.Motion(v), pin.Motion(a)), atol=1e-12
        )


def _inertia_and_coriolis(
    theta: np.ndarray, R: np.ndarray, r_body: np.ndarray, nu: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """H_o and C_o at the point, column by column from Y (no gravity)."""
    r = R @ r_body
    zero, g0 = np.zeros(6), np.zeros(3)
    H = np.column_stack([object_regressor(R, r, nu, zero, e, g0) @ theta for e in np.eye(6)])
    C = np.column_stack([object_regressor(R, r, nu, e, zero, g0) @ theta for e in np.eye(6)])
    return H, C


def test_slotine_li_structure(rng: np.random.Generator) -> None:
    """Y theta = H a_r + C nu_r + g, H symmetric positive definite, dH/dt - 2C skew (finite differences)."""
    for _ in range(5):
        body = _random_body(rng)
        theta = body.as_vector()
        R = pin.exp3(rng.normal(size=3))
        r_body = rng.normal(0.0, 0.2, 3)  # from the point to the origin, object axes
        nu, nu_r, a_r = rng.normal(size=6), rng.normal(size=6), rng.normal(size=6)
        H, C = _inertia_and_coriolis(theta, R, r_body, nu)
        g = object_regressor(R, R @ r_body, nu, np.zeros(6), np.zeros(6)) @ theta
        Y = object_regressor(R, R @ r_body, nu, nu_r, a_r)
        np.testing.assert_allclose(Y @ theta, H @ a_r + C @ nu_r + g, atol=1e-10)
        np.testing.assert_allclose(H, H.T, atol=1e-12)
        assert np.linalg.eigvalsh(H)[0] > 0
        h = 1e-6
        w = nu[3:]
        H_plus, _ = _inertia_and_coriolis(theta, pin.exp3(w * h) @ R, r_body, nu)
        H_minus, _ = _inertia_and_coriolis(theta, pin.exp3(-w * h) @ R, r_body, nu)
        S = (H_plus - H_minus) / (2 * h) - 2 * C
        np.testing.assert_allclose(S + S.T, 0.0, atol=1e-7)


def test_parameters_round_trip(rng: np.random.Generator) -> None:
    """theta -> (m, c, I_c) and theta -> pseudo-inertia -> theta are exact inverses."""
    body = _random_body(rng)
    m, c, I_c = inertial_from_parameters(body.as_vector())
    assert m == pytest.approx(body.mass)
    np.testing.assert_allclose(c, body.com, atol=1e-14)
    np.testing.assert_allclose(I_c, body.inertia, atol=1e-12)
    theta = rng.normal(size=10)
    np.testing.assert_allclose(
        parameters_from_pseudo_inertia(pseudo_inertia(theta)), theta, atol=1e-14
    )


def test_physical_consistency_check(rng: np.random.Generator) -> None:
    """Real bodies pass; a negative moment of inertia or a com far outside the mass fails."""
    body = _random_body(rng)
    assert is_physically_consistent(body.as_vector())
    bad = body.as_vector().copy()
    bad[4] = -0.1  # Ixx < 0
    assert not is_physically_consistent(bad)
    far = InertialParameters(1.0, np.zeros(3), 1e-4 * np.eye(3)).as_vector()
    far[1:4] = [5.0, 0.0, 0.0]  # m c = 5 kg m with the second moments of a 1 cm ball
    assert not is_physically_consistent(far)


def test_projection_is_the_nearest_consistent_point(rng: np.random.Generator) -> None:
    """The eigenvalue clip equals a numerical minimizer of |theta - theta_hat|_Gamma^-1 over J >= 0."""
    proj = ConsistentProjection(gamma=10.0, length=0.45)
    Gi = np.linalg.inv(proj.gain)
    theta_hat = _random_body(rng).as_vector() + rng.normal(0.0, 0.3, 10)
    assert not is_physically_consistent(theta_hat)
    out = proj.project(theta_hat)
    assert is_physically_consistent(out, tolerance=1e-12)
    d = proj._d

    def theta_of(x: np.ndarray) -> np.ndarray:  # J_l = B B^T >= 0 by construction
        B = np.zeros((4, 4))
        B[np.tril_indices(4)] = x
        return parameters_from_pseudo_inertia((B @ B.T) / d[:, None] / d[None, :])

    def cost(x: np.ndarray) -> float:
        e = theta_of(x) - theta_hat
        return float(e @ Gi @ e)

    best = min(
        (
            minimize(cost, rng.normal(0.0, 0.3, 10), method="BFGS", options={"gtol": 1e-12})
            for _ in range(5)
        ),
        key=lambda res: res.fun,
    )
    e = out - theta_hat
    assert float(e @ Gi @ e) <= best.fun + 1e-9
    np.testing.assert_allclose(out, theta_of(best.x), atol=1e-4)


def test_projection_never_moves_away_from_a_rigid_body(rng: np.random.Generator) -> None:
    """For any rigid body theta*, |P(theta) - theta*| <= |theta - theta*| in the Gamma^-1 metric."""
    proj = ConsistentProjection(gamma=10.0, length=0.45)
    Gi = np.linalg.inv(proj.gain)
    for _ in range(20):
        star = _random_body(rng).as_vector()
        theta = star + rng.normal(0.0, 0.5, 10)
        before, after = theta - star, proj.project(theta) - star
        assert after @ Gi @ after <= before @ Gi @ before + 1e-12
    consistent = _random_body(rng).as_vector()
    np.testing.assert_array_equal(proj.project(consistent), consistent)


def test_gain_structure() -> None:
    """Gamma is block diagonal: gamma for m, gamma l^2/2 for each m c_j, 4 gamma l^4 on tr(I)."""
    proj = ConsistentProjection(gamma=10.0, length=0.5)
    G = proj.gain
    assert G[0, 0] == pytest.approx(10.0)
    np.testing.assert_allclose(np.diag(G)[1:4], 10.0 * 0.25 / 2)
    np.testing.assert_allclose(G[0, 1:], 0.0, atol=1e-12)
    np.testing.assert_allclose(G[1:4, 4:], 0.0, atol=1e-12)
    trace = np.array([1.0, 0, 1, 0, 0, 1]) / np.sqrt(3)
    assert trace @ G[4:, 4:] @ trace == pytest.approx(4 * 10.0 * 0.5**4)
    assert np.linalg.eigvalsh(G)[0] > 0
    with pytest.raises(ValueError, match="gamma must be >= 0 and length > 0"):
        ConsistentProjection(gamma=1.0, length=0.0)


HALF = np.array([0.1, 0.15, 0.075])  # [m] half extents of a 0.2 x 0.3 x 0.15 m box


def _cloud_in_box(rng: np.random.Generator, half: np.ndarray = HALF, n: int = 6) -> np.ndarray:
    """theta of point masses drawn inside the box: a body whose mass lies in it."""
    J = np.zeros((4, 4))
    for _ in range(n):
        x = np.append(rng.uniform(-half, half), 1.0)
        J += rng.uniform(0.2, 3.0) * np.outer(x, x)
    return parameters_from_pseudo_inertia(J)


def test_box_support_holds_the_bodies_in_the_box_only(rng: np.random.Generator) -> None:
    """Point masses inside the box (and a solid box) satisfy tr(J Q_k) >= 0; one point mass
    outside a face, or a mass over the bound, does not; the ellipsoid and mass conditions
    are those of Wensing, Kim and Slotine (2018)."""
    support = box_support(HALF, mass_max=40.0)
    for _ in range(20):
        assert is_physically_consistent(_cloud_in_box(rng), support=support)
    solid = InertialParameters(10.0, np.zeros(3), box_inertia(10.0, 2 * HALF)).as_vector()
    assert is_physically_consistent(solid, support=support)
    outside = InertialParameters(1.0, np.array([0.0, 0.16, 0.0]), 1e-6 * np.eye(3)).as_vector()
    assert is_physically_consistent(outside)  # a rigid body, but not one in the box
    assert not is_physically_consistent(outside, support=support)
    heavy = InertialParameters(41.0, np.zeros(3), box_inertia(41.0, 2 * HALF)).as_vector()
    assert not is_physically_consistent(heavy, support=support)
    ball = box_support(HALF, semi_axes=np.full(3, 0.1))
    corner = InertialParameters(1.0, np.array([0.09, 0.09, 0.0]), 1e-6 * np.eye(3)).as_vector()
    assert is_physically_consistent(corner, support=box_support(HALF))
    assert not is_physically_consistent(corner, support=ball)
    with pytest.raises(ValueError, match="half_extents must be 3 positive lengths"):
        box_support([0.1, 0.0, 0.1])


def test_support_projection_is_the_nearest_point_in_the_set(rng: np.random.Generator) -> None:
    """The projection onto J >= 0 and the box (and mass bound) equals a numerical minimizer
    (SLSQP over J_l = B B^T with the conditions as constraints) of |theta - theta_hat|_Gamma^-1,
    and its centre of mass is inside the box."""
    support = box_support(HALF, mass_max=30.0)
    proj = ConsistentProjection(gamma=10.0, length=0.45, support=support)
    Gi = np.linalg.inv(proj.gain)
    d = proj._d
    for trial in range(3):
        theta_hat = _cloud_in_box(rng) + rng.normal(0.0, 0.4, 10) * np.array(
            [4.0, 1.0, 1.0, 1.0, 0.1, 0.05, 0.1, 0.05, 0.05, 0.1]
        )
        theta_hat[2] += 1.5 * theta_hat[0] * HALF[1]  # centre of mass pushed out in y
        assert not is_physically_consistent(theta_hat, support=support)
        out = proj.project(theta_hat)
        assert is_physically_consistent(out, support=support)
        _, com, _ = inertial_from_parameters(out)
        assert np.all(np.abs(com) <= HALF * (1 + 1e-9))

        def theta_of(x: np.ndarray) -> np.ndarray:
            B = np.zeros((4, 4))
            B[np.tril_indices(4)] = x
            return parameters_from_pseudo_inertia((B @ B.T) / d[:, None] / d[None, :])

        def cost(x: np.ndarray, target: np.ndarray = theta_hat) -> float:
            e = theta_of(x) - target
            return float(e @ Gi @ e)

        cons = [
            {"type": "ineq", "fun": lambda x, k=k: support.values(pseudo_inertia(theta_of(x)))[k]}
            for k in range(len(support.offsets))
        ]
        start = np.linalg.cholesky(proj.scaled(out) + 1e-6 * np.eye(4))[np.tril_indices(4)]
        best = min(
            (
                minimize(
                    cost,
                    x0,
                    method="SLSQP",
                    constraints=cons,
                    options={"ftol": 1e-14, "maxiter": 500},
                )  # fmt: skip
                for x0 in (start, start + rng.normal(0.0, 0.05, 10))
            ),
            key=lambda res: res.fun if res.success else np.inf,
        )
        e = out - theta_hat
        assert float(e @ Gi @ e) <= best.fun * (1 + 1e-6) + 1e-10, trial


def test_support_projection_never_moves_away_from_a_body_in_the_box(
    rng: np.random.Generator,
) -> None:
    """For any body whose mass lies in the box, projecting an estimate onto the box's set
    cannot increase its Gamma^-1 distance to it (the adaptive law's Lyapunov argument)."""
    support = box_support(HALF, semi_axes=np.sqrt(3.0) * HALF, mass_max=60.0)
    proj = ConsistentProjection(gamma=10.0, length=0.45, support=support)
    Gi = np.linalg.inv(proj.gain)
    for _ in range(20):
        star = _cloud_in_box(rng)
        theta = star + rng.normal(0.0, 1.0, 10) * np.array(
            [3.0, 1.0, 1.0, 1.0, 0.1, 0.05, 0.1, 0.05, 0.05, 0.1]
        )
        out = proj.project(theta)
        assert is_physically_consistent(out, support=support)
        before, after = theta - star, out - star
        assert after @ Gi @ after <= before @ Gi @ before + 1e-12
    inside = _cloud_in_box(rng)
    np.testing.assert_array_equal(proj.project(inside), inside)
