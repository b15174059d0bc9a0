"""The spatial helpers (Pinocchio's skew and SE3 actions) against cross products."""

from __future__ import annotations

import numpy as np

from coop_qp.spatial import skew, twist_shift, wrench_shift


def test_skew_is_the_cross_product_matrix() -> None:
    """skew(v) @ w equals numpy's cross(v, w), and skew(v) is antisymmetric; lists accepted."""
    rng = np.random.default_rng(0)
    for _ in range(20):
        v, w = rng.normal(size=3), rng.normal(size=3)
        np.testing.assert_allclose(skew(v) @ w, np.cross(v, w), atol=1e-15)
        np.testing.assert_array_equal(skew(v), -skew(v).T)
    np.testing.assert_array_equal(skew([1, 2, 3]), skew(np.array([1.0, 2.0, 3.0])))


def test_twist_shift_is_the_rigid_body_velocity_of_another_point() -> None:
    """For a body with twist [v_A; omega] at A, twist_shift(r) gives v_B = v_A + omega x r at
    B = A + r (the velocity of a point moving with the body), and omega unchanged."""
    rng = np.random.default_rng(1)
    for _ in range(20):
        v_A, omega, r = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
        twist_B = twist_shift(r) @ np.concatenate([v_A, omega])
        np.testing.assert_allclose(twist_B[:3], v_A + np.cross(omega, r), atol=1e-14)
        np.testing.assert_allclose(twist_B[3:], omega, atol=0)


def test_wrench_shift_moves_the_moment_point_and_is_the_dual_of_twist_shift() -> None:
    """A force f and moment m at A are, about B = A - r, f and m + r x f; the power
    wrench . twist is the same at both points (wrench_shift(r) == twist_shift(r).T)."""
    rng = np.random.default_rng(2)
    for _ in range(20):
        f, m, r = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
        w_B = wrench_shift(r) @ np.concatenate([f, m])
        np.testing.assert_allclose(w_B[:3], f, atol=0)
        np.testing.assert_allclose(w_B[3:], m + np.cross(r, f), atol=1e-14)
        np.testing.assert_array_equal(wrench_shift(r), twist_shift(r).T)
        twist_B = rng.normal(size=6)  # body twist at B; at A = B + r it is twist_shift(r) @ it
        np.testing.assert_allclose(
            w_B @ twist_B, np.concatenate([f, m]) @ (twist_shift(r) @ twist_B), atol=1e-12
        )
