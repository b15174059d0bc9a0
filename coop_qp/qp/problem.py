"""The QP data model: a problem with named constraint blocks, and a checked solution.

Shaped after qpsolvers' ``Problem``/``Solution`` with ProxQP's double-sided inequalities::

    minimize    1/2 x^T H x + g^T x
    subject to  A x = b               (equalities, blocks ``eq_blocks``)
                l <= C x <= u         (inequalities, blocks ``in_blocks``; +-inf allowed)
                lb <= x <= ub         (box; +-inf allowed)

Every row of ``A`` and ``C`` belongs to exactly one named :class:`Block` with a relaxation
:class:`Priority`, so a solver failure can say which constraints it
relaxed. Duals follow ProxQP's sign convention: ``H x + g + A^T y + C^T z + z_box = 0``
with ``z > 0`` where the upper bound is active and ``z < 0`` where the lower one is.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from coop_qp.kernels import JIT
from coop_qp.kernels.kkt import kkt

INF = np.inf


class Priority(IntEnum):
    """When a constraint block may give way, lowest first (see :mod:`coop_qp.qp.relaxation`).

    ``HARD`` rows never give way: the arms' and the object's dynamics, the rigid grasps
    and the torque limits.
    """

    SQUEEZE = 1  # the optional equality to a desired internal force
    TRACKING = 2  # the object acceleration task where it is a constraint (minimax variant)
    INTERNAL_WRENCH = 3  # bounds on the internal wrench
    JOINT_LIMITS = 4  # joint position and velocity limits as acceleration bounds
    FRICTION_CONE = 5  # friction grasps: each pad's wrench in its cone (gives way last)
    HARD = 100


@dataclass(frozen=True)
class Block:
    """A contiguous range of constraint rows (or of variables) with a name.

    Attributes:
        name: what the rows are, e.g. ``"torque_limits"``.
        start, stop: row range ``[start, stop)``.
        priority: when these rows may give way (:class:`Priority.HARD`: never).
    """

    name: str
    start: int
    stop: int
    priority: Priority = Priority.HARD

    @property
    def rows(self) -> slice:
        return slice(self.start, self.stop)

    @property
    def size(self) -> int:
        return self.stop - self.start


@dataclass(frozen=True)
class QPProblem:
    """One dense QP (see the module docstring). Arrays are owned by the problem, except
    a compiled fast path's live problem, rewritten in place every tick: a solver copies
    what it keeps between solves.

    Attributes:
        H: (n, n) symmetric positive semi-definite cost matrix.
        g: (n,) linear cost.
        A, b: (n_eq, n), (n_eq,) equalities.
        C, l, u: (n_in, n), (n_in,), (n_in,) inequalities.
        lb, ub: (n,) variable bounds.
        eq_blocks, in_blocks: the named row blocks of ``A`` and ``C`` (cover every row).
        variables: the named variable blocks (cover every variable).
    """

    H: np.ndarray
    g: np.ndarray
    A: np.ndarray
    b: np.ndarray
    C: np.ndarray
    l: np.ndarray
    u: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    eq_blocks: tuple[Block, ...] = ()
    in_blocks: tuple[Block, ...] = ()
    variables: tuple[Block, ...] = ()
    _has_box: bool = field(init=False, repr=False, compare=False, default=False)

    def __post_init__(self) -> None:
        n = self.g.shape[0]
        shapes = {
            "H": (self.H.shape, (n, n)),
            "A": (self.A.shape, (self.b.shape[0], n)),
            "C": (self.C.shape, (self.l.shape[0], n)),
            "u": (self.u.shape, self.l.shape),
            "lb": (self.lb.shape, (n,)),
            "ub": (self.ub.shape, (n,)),
        }
        for name, (got, want) in shapes.items():
            if got != want:
                raise ValueError(f"QPProblem.{name} has shape {got}, expected {want}.")
        for name, blocks, rows in (
            ("eq_blocks", self.eq_blocks, self.n_eq),
            ("in_blocks", self.in_blocks, self.n_in),
        ):
            if blocks and (
                blocks[0].start != 0
                or blocks[-1].stop != rows
                or any(a.stop != b.start for a, b in zip(blocks, blocks[1:], strict=False))
            ):
                raise ValueError(f"QPProblem.{name} must cover rows 0..{rows} contiguously.")
        has_box = bool(np.isfinite(self.lb).any() or np.isfinite(self.ub).any())
        object.__setattr__(self, "_has_box", has_box)

    @property
    def n(self) -> int:
        return int(self.g.shape[0])

    @property
    def n_eq(self) -> int:
        return int(self.b.shape[0])

    @property
    def n_in(self) -> int:
        return int(self.l.shape[0])

    @property
    def has_box(self) -> bool:
        return self._has_box


@dataclass(frozen=True)
class Residuals:
    """KKT residuals of a candidate solution, infinity norms, in the problem's own units.

    Attributes:
        primal: largest violation of ``A x = b``, ``l <= C x <= u``, ``lb <= x <= ub``.
        dual: ``|H x + g + A^T y + C^T z + z_box|``.
        complementarity: largest ``|z_k| * (distance of row k to the bound its sign
            selects)``; a multiplier on a side without a bound counts with distance 1.
        scale: ``max(1, |g|, |y|, |z|, |z_box|)``, the size of the terms the dual residual
            and the complementarity are made of.
    """

    primal: float
    dual: float
    complementarity: float
    scale: float = 1.0

    def ok(self, primal: float, dual: float) -> bool:
        """Primal residual within ``primal`` (absolute: the rows are scaled); dual residual
        and complementarity within ``dual`` relative to :attr:`scale` (a relaxed problem's
        slack weights make multipliers of 1e6)."""
        d = dual * self.scale
        return bool(self.primal <= primal and self.dual <= d and self.complementarity <= d)


def kkt_residuals(
    problem: QPProblem,
    x: np.ndarray,
    y: np.ndarray,
    z: np.ndarray,
    z_box: np.ndarray,
) -> Residuals:
    """KKT residuals of ``(x, y, z, z_box)`` for ``problem``, computed independently of any solver.

    Row scales matter: the builder writes every block in units where 1 is a meaningful
    amount (torques divided by their limits, internal wrenches by their bounds). Non-finite
    inputs give NaN residuals, which no tolerance accepts. Compiled
    (:func:`coop_qp.kernels.kkt.kkt`) when the kernels are; the numpy code below is the
    reference the tests compare it with.
    """
    p = problem
    if JIT:
        return Residuals(*kkt(p.H, p.g, p.A, p.b, p.C, p.l, p.u, p.lb, p.ub, x, y, z, z_box))
    Cx = p.C @ x
    values = np.concatenate([Cx, x])
    # Stacked bounds of [C x; x] and where they are finite.
    hi = np.concatenate([p.u, p.ub])
    lo = np.concatenate([p.l, p.lb])
    gap_hi, gap_lo = np.isfinite(hi), np.isfinite(lo)
    primal = np.max(
        np.concatenate([_ZERO, np.abs(p.A @ x - p.b), lo - values, values - hi]), initial=0.0
    )
    dual = np.max(np.abs(p.H @ x + p.g + z_box + p.A.T @ y + p.C.T @ z), initial=0.0)
    mult = np.concatenate([z, z_box])
    # On a side without a bound a multiplier must be zero: it counts with distance 1.
    upper = np.maximum(mult, 0.0) * np.where(gap_hi, np.abs(hi - values), 1.0)
    lower = np.maximum(-mult, 0.0) * np.where(gap_lo, np.abs(values - lo), 1.0)
    comp = np.max(np.concatenate([_ZERO, upper, lower]))
    scale = np.max(np.abs(np.concatenate([_ONE, p.g, y, mult])))
    return Residuals(float(primal), float(dual), float(comp), float(scale))


_ZERO = np.zeros(1)
_ONE = np.ones(1)


@dataclass(frozen=True)
class QPSolution:
    """What a solver returned, with its checked residuals.

    Attributes:
        x, y, z, z_box: primal and dual solution (ProxQP sign convention).
        found: the solver says solved *and* the residuals pass the solver's own check.
        status: the solver's status, as text.
        iterations: solver iterations (0 where the backend does not say).
        solve_time_us: wall time of update + solve [us].
        residuals: :func:`kkt_residuals` of the returned point.
        relaxed: names of the constraint blocks given slacks to obtain this solution.
    """

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    z_box: np.ndarray
    found: bool
    status: str
    iterations: int
    solve_time_us: float
    residuals: Residuals
    relaxed: tuple[str, ...] = field(default_factory=tuple)
