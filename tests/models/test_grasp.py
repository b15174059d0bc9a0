"""Grasp matrix and the non-squeezing decomposition of grasp wrenches (Erhart-Hirche)."""

from __future__ import annotations

import numpy as np
import pytest

from coop_qp.models.grasp import (
    grasp_matrix,
    internal_magnitudes,
    non_squeezing_inverse,
    split_wrenches,
)


def test_grasp_matrix_sums_forces_and_moments(rng):
    """W F_c is the total wrench about the reference point (checked by summing r x f)."""
    pts = rng.normal(size=(3, 3))
    ref = rng.normal(size=3)
    F = rng.normal(size=(3, 6))
    total = grasp_matrix(pts, ref) @ F.reshape(-1)
    np.testing.assert_allclose(total[:3], F[:, :3].sum(0))
    np.testing.assert_allclose(
        total[3:], sum(F[i, 3:] + np.cross(pts[i] - ref, F[i, :3]) for i in range(3))
    )


@pytest.mark.parametrize("n", [2, 3, 4])
def test_non_squeezing_inverse_is_a_right_inverse_invariant_to_the_reference(rng, n):
    """W W^+ = I, and the manipulating/internal split does not depend on the reference point."""
    pts = rng.normal(size=(n, 3)) * 0.3
    for ref in (pts.mean(0), rng.normal(size=3)):
        np.testing.assert_allclose(
            grasp_matrix(pts, ref) @ non_squeezing_inverse(pts, ref), np.eye(6), atol=1e-10
        )
    F = rng.normal(size=(n, 6))
    P = [
        np.eye(6 * n) - non_squeezing_inverse(pts, ref) @ grasp_matrix(pts, ref)
        for ref in (pts[0], rng.normal(size=3) * 5)
    ]
    np.testing.assert_allclose(P[0] @ F.reshape(-1), P[1] @ F.reshape(-1), atol=1e-9)


@pytest.mark.parametrize("n", [2, 3])
def test_rigid_body_acceleration_of_the_virtual_pieces_is_not_squeezing(rng, n):
    """Grasp loads that give the virtual pieces (mass m_i, inertia J_i at each grasp) one
    rigid-body acceleration have zero internal part: the defining property of the
    non-squeezing inverse."""
    pts = rng.normal(size=(n, 3)) * 0.3
    m = np.full(n, 1.0 / n)
    centroid = pts.mean(0)
    r = pts - centroid
    kappa = np.mean(np.sum(r * r, axis=1))
    a, alpha = rng.normal(size=3), rng.normal(size=3)
    F = np.array(
        [np.r_[m[i] * (a + np.cross(alpha, r[i])), m[i] * kappa * alpha] for i in range(n)]
    )
    assert np.abs(split_wrenches(F, pts).internal).max() < 1e-12


def test_a_squeeze_is_internal_and_has_its_magnitude():
    """Two equal and opposite forces along the line of the grasps are all internal, with
    the squeeze's magnitude; the Moore-Penrose inverse about a distant point disagrees."""
    pts = np.array([[0.0, -0.15, 0.0], [0.0, 0.15, 0.0]])
    F = np.zeros((2, 6))
    F[0, 1], F[1, 1] = 20.0, -20.0
    split = split_wrenches(F, pts)
    np.testing.assert_allclose(split.internal, F, atol=1e-12)
    assert internal_magnitudes(split.internal) == pytest.approx((20.0, 0.0))
    # Lifting a weight evenly is not squeezing.
    lift = np.zeros((2, 6))
    lift[:, 2] = 9.81
    assert np.abs(split_wrenches(lift, pts).internal).max() < 1e-12


def test_moore_penrose_split_depends_on_the_unit_of_length_ours_does_not(rng):
    """The Moore-Penrose split mixes N and N m, so the same loads expressed in millimetres
    are split differently; the non-squeezing split is unit invariant. (The orthogonal
    projector onto null(W) is invariant to the reference point, so that is not where the
    Moore-Penrose split goes wrong: NOTES.md's remark is about this metric.)"""
    pts = rng.normal(size=(2, 3)) * 0.3
    F = rng.normal(size=(2, 6))
    to_mm = np.r_[np.ones(3), 1e3 * np.ones(3)]  # N stays N, N m becomes N mm

    def mp_internal(points, loads):
        W = grasp_matrix(points, points.mean(0))
        flat = loads.reshape(-1)
        return (flat - np.linalg.pinv(W) @ (W @ flat)).reshape(loads.shape)

    mp_m, mp_mm = mp_internal(pts, F), mp_internal(pts * 1e3, F * to_mm) / to_mm
    assert np.abs(mp_m - mp_mm).max() > 1e-2
    ours_m = split_wrenches(F, pts).internal
    ours_mm = split_wrenches(F * to_mm, pts * 1e3).internal / to_mm
    np.testing.assert_allclose(ours_m, ours_mm, atol=1e-9)


def test_torque_weighted_split_sums_to_v_and_spares_the_weaker_arm(rng):
    """The 1/taubar split satisfies u_1 + K u_2 = v, is the min-norm split for M_i = I, and
    loads the arm with the lower limits less than the min-norm split does."""
    from coop_qp.models.grasp import min_norm_split, torque_weighted_split, transfer_matrix

    p_1, p_2 = np.array([0.4, -0.15, 0.3]), np.array([0.4, 0.15, 0.3])
    v = rng.normal(size=6) * [20, 20, 20, 2, 2, 2]
    J = [rng.normal(size=(6, 7)), rng.normal(size=(6, 6))]
    strong, weak = np.full(7, 80.0), np.full(6, 8.0)
    split = torque_weighted_split(v, p_1, p_2, (J[0], J[1]), (strong, weak))
    K = transfer_matrix(p_1, p_2)
    np.testing.assert_allclose(split.u_1 + K @ split.u_2, v, atol=1e-9)
    eye = torque_weighted_split(v, p_1, p_2, (np.eye(6), np.eye(6)), (np.ones(6), np.ones(6)))
    plain = min_norm_split(v, p_1, p_2)
    np.testing.assert_allclose(eye.u_1, plain.u_1, atol=1e-8)
    np.testing.assert_allclose(eye.u_2, plain.u_2, atol=1e-8)
    weak_ratio = np.max(np.abs(J[1].T @ split.u_2) / weak)
    assert weak_ratio < np.max(np.abs(J[1].T @ plain.u_2) / weak)
