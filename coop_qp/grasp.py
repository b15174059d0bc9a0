"""Grasp matrix and the decomposition of grasp wrenches into manipulating and internal parts.

With grasp points ``p_i`` and a reference point ``p_o`` (world axes), the wrench ``F_c,i``
that grasp i applies to the object at ``p_i`` contributes ``W_i F_c,i`` to the wrench at
``p_o``, ``W_i = [[I, 0], [[rho_i x], I]]``, ``rho_i = p_i - p_o`` (paper 2, section 2).
``F_o = W F_c`` with ``W = [W_1 ... W_N]`` (6 x 6N). The internal wrench is the part of
``F_c`` in ``null(W)``: it squeezes or twists the object and does not move it.

Which part is "manipulating" depends on the generalized inverse ``W^+`` used for
``F_c = W^+ F_o + F_int``. The Moore-Penrose inverse depends on the reference point and
mixes force and moment units, and can report squeezing that is not there. We use the
non-squeezing inverse of Erhart and Hirche (IEEE T-RO 2015): each grasp carries a virtual
mass ``m_i`` and inertia ``J_i``; the manipulating wrenches are those that give every
virtual piece the same rigid-body acceleration. Its defining property, tested: loads that
accelerate the virtual pieces as one rigid body have zero internal part. We take equal
shares ``m_i = 1/N`` and ``J_i = m_i kappa I`` with ``kappa`` the mean squared distance of
the grasp points from their centroid, so the split is invariant to the reference point and
to the unit of length.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from coop_qp.spatial import skew


def grasp_matrix(grasp_points: npt.ArrayLike, reference: npt.ArrayLike) -> np.ndarray:
    """``W`` (6, 6N): maps stacked grasp wrenches (about each grasp point) to the wrench at
    ``reference``, world axes."""
    pts = np.atleast_2d(np.asarray(grasp_points, dtype=float))
    ref = np.asarray(reference, dtype=float)
    W = np.zeros((6, 6 * len(pts)))
    for i, p in enumerate(pts):
        W[:, 6 * i : 6 * i + 6] = np.eye(6)
        W[3:, 6 * i : 6 * i + 3] = skew(p - ref)
    return W


@dataclass(frozen=True)
class WrenchSplit:
    """Grasp wrenches split into manipulating and internal parts, each (N, 6) [N; N m]."""

    manipulating: np.ndarray
    internal: np.ndarray


def non_squeezing_inverse(
    grasp_points: npt.ArrayLike,
    reference: npt.ArrayLike,
    masses: npt.ArrayLike | None = None,
    inertias: npt.ArrayLike | None = None,
) -> np.ndarray:
    """Erhart-Hirche non-squeezing generalized inverse ``W^+`` (6N, 6) with ``W W^+ = I``.

    Args:
        grasp_points: (N, 3) grasp points [m], world.
        reference: the point [m] about which the object wrench is expressed.
        masses: (N,) virtual masses (relative weights); default equal.
        inertias: (N, 3, 3) virtual inertias; default ``m_i kappa I`` (module docstring).
    """
    pts = np.atleast_2d(np.asarray(grasp_points, dtype=float))
    n = len(pts)
    m = np.full(n, 1.0 / n) if masses is None else np.asarray(masses, dtype=float)
    m_total = m.sum()
    centroid = (m[:, None] * pts).sum(axis=0) / m_total
    r = pts - centroid
    if inertias is None:
        kappa = max(float(np.mean(np.sum(r * r, axis=1))), 1e-12)
        J = (m / m_total)[:, None, None] * kappa * np.eye(3)[None]
    else:
        J = np.asarray(inertias, dtype=float)
    J_star = np.zeros((3, 3))
    for i in range(n):
        S = skew(r[i])
        J_star += J[i] - m[i] * S @ S
    J_star_inv = np.linalg.inv(J_star)
    # Wrench at the reference -> wrench at the centroid.
    to_centroid = np.eye(6)
    to_centroid[3:, :3] = skew(np.asarray(reference, dtype=float) - centroid)
    G = np.zeros((6 * n, 6))
    for i in range(n):
        S = skew(r[i])
        G[6 * i : 6 * i + 3, :3] = (m[i] / m_total) * np.eye(3)
        G[6 * i : 6 * i + 3, 3:] = -m[i] * S @ J_star_inv
        G[6 * i + 3 : 6 * i + 6, 3:] = J[i] @ J_star_inv
    return G @ to_centroid


def split_wrenches(grasp_wrenches: npt.ArrayLike, grasp_points: npt.ArrayLike) -> WrenchSplit:
    """Split grasp wrenches (N, 6) (about each grasp point) with the non-squeezing inverse."""
    F = np.asarray(grasp_wrenches, dtype=float)
    pts = np.asarray(grasp_points, dtype=float)
    ref = pts.mean(axis=0)
    W = grasp_matrix(pts, ref)
    manip = non_squeezing_inverse(pts, ref) @ (W @ F.reshape(-1))
    manip = manip.reshape(F.shape)
    return WrenchSplit(manipulating=manip, internal=F - manip)


def internal_magnitudes(internal: np.ndarray) -> tuple[float, float]:
    """Scalar size of an internal wrench (N, 6): RMS over grasps of |force| [N] and of
    |moment| [N m]. For two arms squeezing with 20 N each, the force figure is 20 N."""
    f = float(np.sqrt(np.mean(np.sum(internal[:, :3] ** 2, axis=1))))
    t = float(np.sqrt(np.mean(np.sum(internal[:, 3:] ** 2, axis=1))))
    return f, t
