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

import enum
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from coop_qp.kernels import jit
from coop_qp.kernels.linalg import cross, mm, mv, skew
from coop_qp.spatial import wrench_shift

INTERNAL_MARGIN = 0.01
"""Default ``internal_margin`` of the QP controllers: the soft welds' share of the measured
internal wrench."""
INTERNAL_MARGIN_DRY_FRICTION = 0.12
"""Default ``internal_margin`` of a team with dry friction: the friction torque at rest (up
to 1 N m per xArm7 joint) is not in the QP's model and loads the grasps: measured against
20 N / 5 N m bounds, the realized internal wrench exceeds the plan by up to 0.5 N (``qp``,
two Pandas and an xArm7) and 0.54 N m (``qp_minimax`` on ``three_arm_box``), about a tenth
of the moment bound (docs/qp.md, "Internal bounds as measured")."""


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


@jit
def non_squeezing_shares(
    grasp_points: np.ndarray, reference: np.ndarray, wrench: np.ndarray
) -> np.ndarray:
    """``W^+ F`` (N, 6) with equal virtual masses (:func:`non_squeezing_inverse`'s default):
    the manipulating wrench of each grasp [N; N m], about its grasp point, that produces the
    object wrench ``wrench`` (6,) given about ``reference`` (3,) [m] (world axes, points
    (N, 3) [m]). The block that the ``non_squeezing`` allocator and the internal-wrench split
    of the reported metrics both run."""
    N = grasp_points.shape[0]
    c = np.zeros(3)
    for k in range(N):
        c += grasp_points[k]
    c /= N
    rel = grasp_points - c
    kappa = 0.0
    for k in range(N):
        kappa += rel[k, 0] ** 2 + rel[k, 1] ** 2 + rel[k, 2] ** 2
    kappa = max(kappa / N, 1e-12)
    # J* = sum_i J_i - m_i [r_i x]^2 with m_i = 1/N, J_i = m_i kappa I.
    J_star = np.zeros((3, 3))
    for k in range(N):
        S = skew(rel[k])
        J_star += (1.0 / N) * kappa * np.eye(3) - (1.0 / N) * mm(S, S)
    f = wrench[0:3]
    # The wrench moved from the reference to the centroid, then its moment spread.
    n_c = mv(np.linalg.inv(J_star), wrench[3:6] + cross(reference - c, f))
    out = np.empty((N, 6))
    for k in range(N):
        out[k, 0:3] = f / N - cross(rel[k], n_c) / N
        out[k, 3:6] = kappa / N * n_c
    return out


@jit
def internal_wrenches(grasp_wrenches: np.ndarray, grasp_points: np.ndarray) -> np.ndarray:
    """The internal part (N, 6) [N; N m] of grasp wrenches (N, 6) (about each grasp point
    (N, 3) [m], world axes): ``F - W^+ W F`` with the non-squeezing inverse at the centroid.
    The one internal-wrench split: :func:`split_wrenches` and the runner's read-out run it."""
    N = grasp_points.shape[0]
    c = np.zeros(3)
    for k in range(N):
        c += grasp_points[k]
    c /= N
    total = np.zeros(6)  # W F about the centroid
    for k in range(N):
        total[0:3] += grasp_wrenches[k, 0:3]
        total[3:6] += grasp_wrenches[k, 3:6] + cross(grasp_points[k] - c, grasp_wrenches[k, 0:3])
    return grasp_wrenches - non_squeezing_shares(grasp_points, c, total)


def split_wrenches(grasp_wrenches: npt.ArrayLike, grasp_points: npt.ArrayLike) -> WrenchSplit:
    """Split grasp wrenches (N, 6) (about each grasp point) with the non-squeezing inverse
    (:func:`internal_wrenches`)."""
    F = np.ascontiguousarray(grasp_wrenches, dtype=float)
    internal = internal_wrenches(F, np.ascontiguousarray(grasp_points, dtype=float))
    return WrenchSplit(manipulating=F - internal, internal=internal)


def internal_magnitudes(internal: np.ndarray) -> tuple[float, float]:
    """Scalar size of an internal wrench (N, 6): RMS over grasps of |force| [N] and of
    |moment| [N m]. For two arms squeezing with 20 N each, the force figure is 20 N."""
    f = float(np.sqrt(np.mean(np.sum(internal[:, :3] ** 2, axis=1))))
    t = float(np.sqrt(np.mean(np.sum(internal[:, 3:] ** 2, axis=1))))
    return f, t


def non_squeezing_projector(grasp_points: npt.ArrayLike) -> np.ndarray:
    """``P = I - W^+ W`` (6N, 6N): the internal part ``P F`` of stacked grasp wrenches, with
    the non-squeezing inverse at the grasp centroid, exactly as :func:`split_wrenches` (tested)."""
    pts = np.asarray(grasp_points, dtype=float)
    ref = pts.mean(axis=0)
    W = grasp_matrix(pts, ref)
    return np.eye(W.shape[1]) - non_squeezing_inverse(pts, ref) @ W


# -- Two arms: the adaptive paper's grasp matrix, projector and minimum-norm split -------
#
# Two-arm grasp kinematics of the adaptive paper, section 2 (and the split of section 4).
#
# Two hands rigidly hold the object at grasp points ``p_1``, ``p_2`` (hand frame origins,
# world). With ``rho_i = p_i - c`` (``c`` the centre of mass, world axes) and ``Q_i = [rho_i x]``:
#
# * ``W_i = [[I, 0], [Q_i, I]]``, ``W = [W_1, W_2]`` (6 x 12): ``F_o = W F_c`` (eq. 2.3), with
#   ``F_c = [f_1; n_1; f_2; n_2]`` the wrenches the hands apply to the object, moments about
#   their own grasp points, and ``F_o`` the resultant at ``c``.
# * The weighted right inverse ``W_A^+ = A W^T (W A W^T)^-1`` with the paper's (indefinite)
#   weight ``A = diag([[0, aI], [aI, 0]], [[0, aI], [aI, 0]])`` is, in closed form,
#   ``W_A^+ = 1/2 [[I, 0], [-Q_1, I], [I, 0], [-Q_2, I]]`` (section 2.3): each hand takes half
#   of the object wrench, moved to its own grasp point. ``W W_A^+ = I``.
# * The projector onto ``null(W)`` along ``range(W_A^+)``, ``P = I - W_A^+ W`` (printed as
#   ``I - W_A^+ W_A``: a typo), depends only on ``Q_1 - Q_2 = [(p_1 - p_2) x]``, not on ``c``:
#   it can be computed without knowing the centre of mass (tested numerically). ``P`` is
#   oblique (``P^2 = P``, ``W P = 0``, ``P != P^T``). The internal wrench is ``P F_c``.
#
# The minimum-norm split of the motion command (section 4, eqs. 4.14-4.20, corrected, see
# NOTES.md): with ``K = W_1^-1 W_2 = [[I, 0], [[(p_2 - p_1) x], I]]`` (again free of ``c``),
# ``min 1/2 (|u_1|^2 + |u_2|^2)`` subject to ``u_1 + K u_2 = v`` gives
# ``u_1 = (I + K K^T)^-1 v``, ``u_2 = K^T (I + K K^T)^-1 v``. The printed (4.19) and (4.20) are
# the same expression, and (4.16) lacks the transpose of ``du_2/du_1``.
#
# All arrays are world-aligned; wrenches are ``[N; N m]``, positions ``[m]``.


def _point(p: npt.ArrayLike, name: str) -> np.ndarray:
    arr = np.asarray(p, dtype=float)
    # A scalar finiteness test (NaN and inf propagate through the sum): ~10x cheaper.
    if arr.shape != (3,) or not math.isfinite(arr[0] + arr[1] + arr[2]):
        raise ValueError(f"{name} must be 3 finite coordinates [m], got {p!r}.")
    return arr


def grasp_matrix_two(p_1: npt.ArrayLike, p_2: npt.ArrayLike, com: npt.ArrayLike) -> np.ndarray:
    """``W = [W_1, W_2]`` (6, 12) of eq. (2.3), for the resultant about ``com`` [m], world."""
    c = _point(com, "com")
    W = np.zeros((6, 12))
    for k, p in enumerate((_point(p_1, "p_1"), _point(p_2, "p_2"))):
        W[:, 6 * k : 6 * k + 6] = np.eye(6)
        W[3:, 6 * k : 6 * k + 3] = skew(p - c)
    return W


def paper_weight(alpha: float = 1.0) -> np.ndarray:
    """The paper's weight ``A`` (12, 12) of section 2.3 (indefinite: ``+-alpha`` eigenvalues)."""
    block = np.zeros((6, 6))
    block[:3, 3:] = alpha * np.eye(3)
    block[3:, :3] = alpha * np.eye(3)
    return np.kron(np.eye(2), block)


def weighted_right_inverse(W: npt.ArrayLike, A: npt.ArrayLike) -> np.ndarray:
    """``W_A^+ = A W^T (W A W^T)^-1`` (12, 6), from the definition (section 2.3)."""
    W = np.asarray(W, dtype=float)
    A = np.asarray(A, dtype=float)
    AWt = A @ W.T
    return AWt @ np.linalg.inv(W @ AWt)


def grasp_inverse_two(p_1: npt.ArrayLike, p_2: npt.ArrayLike, com: npt.ArrayLike) -> np.ndarray:
    """The closed form ``W_A^+ = 1/2 [[I, 0], [-Q_1, I], [I, 0], [-Q_2, I]]`` (12, 6)."""
    c = _point(com, "com")
    G = np.zeros((12, 6))
    for k, p in enumerate((_point(p_1, "p_1"), _point(p_2, "p_2"))):
        G[6 * k : 6 * k + 6] = 0.5 * np.eye(6)
        G[6 * k + 3 : 6 * k + 6, :3] = -0.5 * skew(p - c)
    return G


def paper_projector(p_1: npt.ArrayLike, p_2: npt.ArrayLike) -> np.ndarray:
    """``P = I - W_A^+ W`` (12, 12) in the paper's closed form, from the grasp points only.

    ``P = 1/2 [[I, 0, -I, 0], [0, I, Q_1 - Q_2, -I], [-I, 0, I, 0], [Q_2 - Q_1, -I, 0, I]]``
    with ``Q_1 - Q_2 = [(p_1 - p_2) x]``.
    """
    D = skew(_point(p_1, "p_1") - _point(p_2, "p_2"))  # Q_1 - Q_2
    I3 = np.eye(3)
    P = 0.5 * np.eye(12)
    P[0:3, 6:9] = -0.5 * I3
    P[3:6, 6:9] = 0.5 * D
    P[3:6, 9:12] = -0.5 * I3
    P[6:9, 0:3] = -0.5 * I3
    P[9:12, 0:3] = -0.5 * D
    P[9:12, 3:6] = -0.5 * I3
    return P


class InternalSplit(enum.Enum):
    """Which complement of ``null(W)`` defines the manipulating part of the grasp wrenches.

    ``PAPER``: ``range(W_A^+)``, each hand carries half of the object wrench as if alone
    (section 2.3). ``NON_SQUEEZING``: Erhart and Hirche (T-RO 2015), the wrenches that
    accelerate equal virtual shares of the object as one rigid body
    (:func:`coop_qp.models.grasp.non_squeezing_inverse`). Both are free of the centre of mass; they
    differ by a bending pair: holding a weight ``F`` with ``W_A^+`` means opposite wrist
    moments ``+-1/4 (p_2 - p_1) x F``, which the non-squeezing split counts as internal.
    """

    PAPER = "paper"
    NON_SQUEEZING = "non_squeezing"


def two_arm_projector(split: InternalSplit, p_1: npt.ArrayLike, p_2: npt.ArrayLike) -> np.ndarray:
    """``P`` (12, 12) onto ``null(W)`` along the manipulating wrenches of ``split``."""
    if split is InternalSplit.PAPER:
        return paper_projector(p_1, p_2)
    pts = np.array([_point(p_1, "p_1"), _point(p_2, "p_2")])
    ref = pts.mean(axis=0)
    return np.eye(12) - non_squeezing_inverse(pts, ref) @ grasp_matrix(pts, ref)


def squeeze_wrench(p_1: npt.ArrayLike, p_2: npt.ArrayLike, force: float) -> np.ndarray:
    """Stacked grasp wrenches (12,) of a squeeze: each hand pushes the object towards the
    other with ``force`` [N] along the line between the grasps (negative: pulls apart).
    It lies in ``null(W)`` for any centre of mass, so ``P f = f``."""
    p_1, p_2 = _point(p_1, "p_1"), _point(p_2, "p_2")
    d = p_2 - p_1
    n = float(np.linalg.norm(d))
    if n < 1e-9:
        raise ValueError("the two grasp points coincide: a squeeze has no direction.")
    u = d / n
    out = np.zeros(12)
    out[0:3] = force * u
    out[6:9] = -force * u
    return out


@dataclass(frozen=True)
class MotionSplit:
    """The motion command shared between the hands: per hand a wrench [N; N m] about its
    own grasp point, world axes, with ``u_1 + K u_2 = v``."""

    u_1: np.ndarray
    u_2: np.ndarray

    @property
    def stacked(self) -> np.ndarray:
        """``[u_1; u_2]`` (12,)."""
        return np.concatenate([self.u_1, self.u_2])


def transfer_matrix(p_1: npt.ArrayLike, p_2: npt.ArrayLike) -> np.ndarray:
    """``K = W_1^-1 W_2`` (6, 6): a wrench about ``p_2`` seen about ``p_1``; ``K = T_2^T``."""
    return wrench_shift(_point(p_2, "p_2") - _point(p_1, "p_1"))


def min_norm_split(v: npt.ArrayLike, p_1: npt.ArrayLike, p_2: npt.ArrayLike) -> MotionSplit:
    """Minimum of ``1/2 (|u_1|^2 + |u_2|^2)`` subject to ``u_1 + K u_2 = v`` (eq. 4.14-4.15).

    Corrected (4.19)-(4.20): ``u_1 = (I + K K^T)^-1 v``, ``u_2 = K^T u_1``.

    Args:
        v: (6,) motion command about ``p_1`` [N; N m], world axes.
        p_1, p_2: grasp points [m], world.
    """
    v = np.asarray(v, dtype=float)
    if v.shape != (6,):
        raise ValueError(f"v must be a 6-vector [N; N m], got shape {v.shape}.")
    K = transfer_matrix(p_1, p_2)
    u_1 = np.linalg.solve(np.eye(6) + K @ K.T, v)
    return MotionSplit(u_1=u_1, u_2=K.T @ u_1)


class MotionSplitRule(enum.Enum):
    """How a two-arm controller shares the object command ``v`` between the hands.

    ``MIN_NORM``: the minimum of ``|u_1|^2 + |u_2|^2`` (:func:`min_norm_split`), blind to
    the arms. ``TORQUE_WEIGHTED``: the minimum of ``sum_i |diag(1/taubar_i) J_i^T u_i|^2``
    (:func:`torque_weighted_split`): each hand's share is weighted by what it costs its
    joints relative to their limits, so the weaker arm carries less.
    """

    MIN_NORM = "min_norm"
    TORQUE_WEIGHTED = "torque_weighted"


def torque_weighted_split(
    v: npt.ArrayLike,
    p_1: npt.ArrayLike,
    p_2: npt.ArrayLike,
    jacobians: tuple[npt.ArrayLike, npt.ArrayLike],
    torque_limits: tuple[npt.ArrayLike, npt.ArrayLike],
) -> MotionSplit:
    """Minimum of ``1/2 sum_i |diag(1/taubar_i) J_i^T u_i|^2`` subject to ``u_1 + K u_2 = v``.

    With ``M_i = J_i diag(taubar_i)^-2 J_i^T`` (6, 6): ``u_1 = M_1^-1 l``,
    ``u_2 = M_2^-1 K^T l``, ``(M_1^-1 + K M_2^-1 K^T) l = v``. ``M_i`` is regularized by
    1e-9 of its trace (a singular arm would otherwise get an undefined share). With
    ``M_1 = M_2 = I`` this is :func:`min_norm_split`.

    Args:
        v: (6,) motion command about ``p_1`` [N; N m], world axes.
        p_1, p_2: grasp points [m], world.
        jacobians: each hand's (6, n_i) frame Jacobian, world-aligned axes.
        torque_limits: each arm's (n_i,) joint torque limits ``taubar_i`` [N m], positive.
    """
    v = np.asarray(v, dtype=float)
    if v.shape != (6,):
        raise ValueError(f"v must be a 6-vector [N; N m], got shape {v.shape}.")
    inverses = []
    for J, limit in zip(jacobians, torque_limits, strict=True):
        J = np.asarray(J, dtype=float)
        limit = np.asarray(limit, dtype=float)
        if J.ndim != 2 or J.shape[0] != 6 or limit.shape != (J.shape[1],):
            raise ValueError(
                f"need a (6, n) Jacobian and n torque limits, got {J.shape} and {limit.shape}."
            )
        if not np.all(limit > 0):
            raise ValueError(f"torque limits must be positive [N m], got {limit}.")
        M = (J / limit**2) @ J.T
        M += 1e-9 * max(float(np.trace(M)), 1e-300) * np.eye(6)
        inverses.append(np.linalg.inv(M))
    K = transfer_matrix(p_1, p_2)
    lam = np.linalg.solve(inverses[0] + K @ inverses[1] @ K.T, v)
    return MotionSplit(u_1=inverses[0] @ lam, u_2=inverses[1] @ K.T @ lam)
