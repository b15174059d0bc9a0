"""Grasp matrix and the non-squeezing decomposition of grasp wrenches (Erhart-Hirche)."""

from __future__ import annotations

import numpy as np
import pytest

from coop_qp.grasp import grasp_matrix, internal_magnitudes, non_squeezing_inverse, split_wrenches


def test_grasp_matrix_sums_forces_and_moments(rng):
    """W F_c is the total wrench about the reference point (checked by summing r x f)."""
    pts = rng.normal(size=(3, 3))
    ref = rng.normal(size=3)
    F = rng.normal(size=(3, 6))
    total = grasp_matrix(pts, ref) @ F.reshape(-1)
    np.testing.assert_allclose(total[:3], F[:, :3].sum(0))
    np.testing.assert_allclose(total[3:], sum(F[i, 3:] + np.cross(pts[i] - ref, F[i, :3]) for i in range(3)))


@pytest.mark.parametrize("n", [2, 3, 4])
def test_non_squeezing_inverse_is_a_right_inverse_invariant_to_the_reference(rng, n):
    """W W^+ = I, and the manipulating/internal split does not depend on the reference point."""
    pts = rng.normal(size=(n, 3)) * 0.3
    for ref in (pts.mean(0), rng.normal(size=3)):
        np.testing.assert_allclose(grasp_matrix(pts, ref) @ non_squeezing_inverse(pts, ref), np.eye(6), atol=1e-10)
    F = rng.normal(size=(n, 6))
    P = [np.eye(6 * n) - non_squeezing_inverse(pts, ref) @ grasp_matrix(pts, ref) for ref in (pts[0], rng.normal(size=3) * 5)]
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
    F = np.array([np.r_[m[i] * (a + np.cross(alpha, r[i])), m[i] * kappa * alpha] for i in range(n)])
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


def test_moore_penrose_split_depends_on_the_reference_point(rng):
    """The Moore-Penrose inverse of W gives different internal wrenches for different
    reference points (NOTES.md), the non-squeezing split does not."""
    pts = rng.normal(size=(2, 3)) * 0.3
    F = rng.normal(size=(2, 6)).reshape(-1)

    def mp_internal(ref):
        W = grasp_matrix(pts, ref)
        return F - np.linalg.pinv(W) @ (W @ F)

    assert np.abs(mp_internal(pts.mean(0)) - mp_internal(pts.mean(0) + [1.0, 0.0, 0.0])).max() > 1e-3
