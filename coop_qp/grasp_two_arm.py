"""Two-arm grasp kinematics of the adaptive paper, section 2 (and the split of section 4).

Two hands rigidly hold the object at grasp points ``p_1``, ``p_2`` (hand frame origins,
world). With ``rho_i = p_i - c`` (``c`` the centre of mass, world axes) and ``Q_i = [rho_i x]``:

* ``W_i = [[I, 0], [Q_i, I]]``, ``W = [W_1, W_2]`` (6 x 12): ``F_o = W F_c`` (eq. 2.3), with
  ``F_c = [f_1; n_1; f_2; n_2]`` the wrenches the hands apply to the object, moments about
  their own grasp points, and ``F_o`` the resultant at ``c``.
* The weighted right inverse ``W_A^+ = A W^T (W A W^T)^-1`` with the paper's (indefinite)
  weight ``A = diag([[0, aI], [aI, 0]], [[0, aI], [aI, 0]])`` is, in closed form,
  ``W_A^+ = 1/2 [[I, 0], [-Q_1, I], [I, 0], [-Q_2, I]]`` (section 2.3): each hand takes half
  of the object wrench, moved to its own grasp point. ``W W_A^+ = I``.
* The projector onto ``null(W)`` along ``range(W_A^+)``, ``P = I - W_A^+ W`` (printed as
  ``I - W_A^+ W_A``: a typo), depends only on ``Q_1 - Q_2 = [(p_1 - p_2) x]``, not on ``c``:
  it can be computed without knowing the centre of mass (tested numerically). ``P`` is
  oblique (``P^2 = P``, ``W P = 0``, ``P != P^T``). The internal wrench is ``P F_c``.

The minimum-norm split of the motion command (section 4, eqs. 4.14-4.20, corrected, see
NOTES.md): with ``K = W_1^-1 W_2 = [[I, 0], [[(p_2 - p_1) x], I]]`` (again free of ``c``),
``min 1/2 (|u_1|^2 + |u_2|^2)`` subject to ``u_1 + K u_2 = v`` gives
``u_1 = (I + K K^T)^-1 v``, ``u_2 = K^T (I + K K^T)^-1 v``. The printed (4.19) and (4.20) are
the same expression, and (4.16) lacks the transpose of ``du_2/du_1``.

All arrays are world-aligned; wrenches are ``[N; N m]``, positions ``[m]``.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from coop_qp.grasp import grasp_matrix, non_squeezing_inverse
from coop_qp.spatial import skew, wrench_shift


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


def internal_projector(p_1: npt.ArrayLike, p_2: npt.ArrayLike) -> np.ndarray:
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
    (:func:`coop_qp.grasp.non_squeezing_inverse`). Both are free of the centre of mass; they
    differ by a bending pair: holding a weight ``F`` with ``W_A^+`` means opposite wrist
    moments ``+-1/4 (p_2 - p_1) x F``, which the non-squeezing split counts as internal.
    """

    PAPER = "paper"
    NON_SQUEEZING = "non_squeezing"


def projector(split: InternalSplit, p_1: npt.ArrayLike, p_2: npt.ArrayLike) -> np.ndarray:
    """``P`` (12, 12) onto ``null(W)`` along the manipulating wrenches of ``split``."""
    if split is InternalSplit.PAPER:
        return internal_projector(p_1, p_2)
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
