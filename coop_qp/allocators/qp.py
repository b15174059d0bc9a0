"""The QP allocator: share the augmented-object controller's ``F_o`` among the arms under
the torque limits and the internal-wrench bounds (same interface as ``alpha``).

Variables: ``F_oi`` (6 per arm), the wrench arm i produces at the operational point O
[N; N m], world axes; arm i's torque is ``tau_i = J_i^T F_oi + base_i`` (the controller's
own-gravity, null-space and passive terms, :class:`~coop_qp.allocators.AllocationProblem`).

    minimize    w_e sum_ij (tau_ij / taubar_ij)^2 + eps |F_o,stack / f_ref|^2
    subject to  sum_i F_oi = F_o                                  (TRACKING: gives way first)
                |tau_ij| <= taubar_ij                             (hard)
                |(P F_c)_k| <= bound_k                            (INTERNAL_WRENCH)
                F_c,i in pad i's friction cone (friction grasps)   (FRICTION_CONE)

with ``F_c,i = W(O - p_i) (F_oi - own_i)`` the grasp wrench arm i then applies to the
object about its grasp point (its share minus what its own effector dynamics take) and
``P`` the internal-wrench projector shared with the package (:mod:`coop_qp.models.grasp`). The
torques include each arm's gravity and inertia, which alpha's effort ratios leave out.
On friction grasps the cones (with a minimum normal force and a margin,
:mod:`coop_qp.qp.cooperative.contact_constraints`) replace the per-axis internal bounds, and
the pads' moments are penalized as in the whole-body QP; the squeeze is what the cones need.
If no relaxation solves, the alpha allocation is returned and the failure counted.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from coop_qp.allocators.allocator import Allocation, AllocationProblem, Allocator
from coop_qp.allocators.alpha import AlphaAllocator
from coop_qp.models.grasp import INTERNAL_MARGIN_DRY_FRICTION, non_squeezing_projector
from coop_qp.qp.builder import ProblemBuilder
from coop_qp.qp.cooperative.constraints import internal_scales
from coop_qp.qp.cooperative.contact_constraints import (
    ConeSettings,
    add_friction_cones,
    add_pad_centring,
)
from coop_qp.qp.cooperative.model import independent_rows
from coop_qp.qp.daqp_solver import make_direct_solver
from coop_qp.qp.problem import INF, Block, Priority, QPProblem
from coop_qp.qp.relaxation import RelaxingSolver
from coop_qp.qp.solver import Backend, Tolerances
from coop_qp.spatial import wrench_shift

# The torque rows are tightened by this fraction of the limit, so that a solution within
# the solver's tolerance is never counted as over the limit.
TORQUE_MARGIN = 1e-7


@dataclass(frozen=True)
class GraspLimits:
    """What the grasps allow, shared by the QP allocators: per-axis internal-wrench bounds
    on welds, friction cones and pad centring on friction grasps, and the solver.

    Attributes:
        internal_force: bound on each internal force component [N] (None: off).
        internal_moment: bound on each internal moment component [N m].
        internal_margin: the allocation keeps the internal wrench within ``1 - margin`` of
            its bounds [-]; None: :data:`~coop_qp.models.grasp.INTERNAL_MARGIN_DRY_FRICTION`
            where an arm has dry friction (``AllocationProblem.dry_friction``: its torque at
            rest loads the grasps), else 0 (on such teams the measured peaks hold to 0.1 %).
        cones: friction grasps: minimum/maximum normal force and margin.
        pad_centring: friction grasps: weight of the pads' moments [-].
        solver: backend of every stage: DAQP (called directly; a strictly convex QP of
            6N or 6N + 1 variables, solved in a few active-set iterations), or any other.
        tolerances: solver tolerances.
    """

    internal_force: float | None = 20.0
    internal_moment: float | None = 5.0
    internal_margin: float | None = None
    cones: ConeSettings = field(default_factory=ConeSettings)
    pad_centring: float = 1.0
    solver: Backend = Backend.DAQP
    tolerances: Tolerances = field(default_factory=Tolerances)


@dataclass(frozen=True)
class QPAllocatorSettings(GraspLimits):
    """Settings of :class:`QPAllocator` (the registry builds it with these defaults), beside
    the :class:`GraspLimits`.

    Attributes:
        effort_weight: weight of ``sum (tau/taubar)^2`` [-].
        regularization: weight of ``|F / f_ref|^2`` [-], ``f_ref = max(|F_o|, 1 N)``.
    """

    effort_weight: float = 1.0
    regularization: float = 1e-8


def torque_ratio_rows(problem: AllocationProblem, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The torque ratios as affine functions of the stacked shares.

    Returns:
        ``M`` (sum n_i, n) and ``r0`` (sum n_i,) with ``tau_ij / taubar_ij = (M x)_j + r0_j``
        [-], ``x[6i:6i+6] = F_oi`` [N; N m] (the first ``6N`` of the ``n`` variables) and
        ``tau_i = J_i^T F_oi + base_i`` (:class:`~coop_qp.allocators.AllocationProblem`).
    """
    bases = problem.base_torques or tuple(np.zeros(J.shape[1]) for J in problem.jacobians)
    rows, r0 = [], []
    for i, (J, limit, base) in enumerate(
        zip(problem.jacobians, problem.torque_limits, bases, strict=True)
    ):
        s = 1.0 / np.asarray(limit, dtype=float)
        M = np.zeros((J.shape[1], n))
        M[:, 6 * i : 6 * i + 6] = s[:, None] * J.T
        rows.append(M)
        r0.append(s * base)
    return np.vstack(rows), np.concatenate(r0)


def add_internal_wrench_bounds(
    b: ProblemBuilder,
    problem: AllocationProblem,
    force: float,
    moment: float,
    internal_rows: np.ndarray | None = None,
) -> None:
    """``|(P F_c)_k| <= bound_k`` (priority ``INTERNAL_WRENCH``) over the stacked shares (the
    first ``6N`` variables of ``b``): internal force within ``force`` [N], moment within
    ``moment`` [N m], with ``F_c,i = W(O - p_i) (F_oi - own_i)`` (module docstring)."""
    n_arms = problem.n_arms
    P = non_squeezing_projector(np.asarray(problem.grasp_points, dtype=float))
    R = P / internal_scales(n_arms, force, moment)[:, None]
    keep = independent_rows(P) if internal_rows is None else internal_rows
    shift, offset = grasp_wrench_map(problem, b.n)
    M = R[keep] @ shift
    c = -R[keep] @ offset
    ones = np.ones(keep.size)
    b.add_inequality("internal_wrench", M, c - ones, c + ones, Priority.INTERNAL_WRENCH)


def grasp_wrench_map(problem: AllocationProblem, n_vars: int) -> tuple[np.ndarray, np.ndarray]:
    """``F_c = S x + s0``: the stacked grasp wrenches (about each grasp point, world axes)
    as an affine function of the first ``6N`` of ``n_vars`` variables, the shares ``F_oi``:
    ``F_c,i = W(O - p_i) (F_oi - own_i)``; returns ``(S, s0)``, (6N, n_vars) and (6N,)."""
    n_arms = problem.n_arms
    pts = np.asarray(problem.grasp_points, dtype=float)
    shift = np.zeros((6 * n_arms, n_vars))
    offset = np.zeros(6 * n_arms)
    for i in range(n_arms):
        sl = slice(6 * i, 6 * i + 6)
        shift[sl, sl] = wrench_shift(problem.point - pts[i])
        offset[sl] = -shift[sl, sl] @ problem.own_wrenches[i]
    return shift, offset


def add_grasp_constraints(
    b: ProblemBuilder,
    problem: AllocationProblem,
    settings: GraspLimits,
    internal_rows: np.ndarray | None = None,
) -> None:
    """What the grasps allow: each pad's friction cone (and the pads' centring cost) on a
    friction grasp, else the per-axis internal-wrench bounds of ``settings`` (if any)."""
    if problem.has_contacts:
        weight = max(float(np.linalg.norm(problem.load_wrench[:3])), 1.0)
        shift, offset = grasp_wrench_map(problem, b.n)
        args = (shift, offset, problem.pads, problem.grasp_rotations)
        add_friction_cones(b, *args, settings.cones, weight)
        add_pad_centring(b, *args, settings.pad_centring, weight)
    elif settings.internal_force is not None and settings.internal_moment is not None:
        margin = settings.internal_margin
        if margin is None:
            margin = INTERNAL_MARGIN_DRY_FRICTION if problem.dry_friction else 0.0
        keep = 1.0 - margin
        add_internal_wrench_bounds(
            b,
            problem,
            keep * settings.internal_force,
            keep * settings.internal_moment,
            internal_rows,
        )


def add_sum_equality(b: ProblemBuilder, problem: AllocationProblem) -> float:
    """``sum_i F_oi = F_o`` (priority ``TRACKING``: gives way first), rows divided by
    ``f_ref = max(|f_o|, 1 N)``; returns ``f_ref`` [N]."""
    f_ref = max(float(np.linalg.norm(problem.F_o[:3])), 1.0)
    S = np.zeros((6, b.n))
    for i in range(problem.n_arms):
        S[:, 6 * i : 6 * i + 6] = np.eye(6) / f_ref
    b.add_equality("tracking", S, problem.F_o / f_ref, Priority.TRACKING)
    return f_ref


def share_blocks(n_arms: int) -> tuple[Block, ...]:
    """The named variable blocks ``F_o:i`` of the stacked shares."""
    return tuple(Block(f"F_o:{i}", 6 * i, 6 * i + 6) for i in range(n_arms))


def allocation_problem(
    problem: AllocationProblem,
    settings: QPAllocatorSettings,
    internal_rows: np.ndarray | None = None,
) -> QPProblem:
    """The allocation QP of one tick (module docstring); ``internal_rows`` are the bounded
    rows of the internal-wrench projector (default :func:`independent_rows`)."""
    n = 6 * problem.n_arms
    b = ProblemBuilder(n, share_blocks(problem.n_arms))
    f_ref = add_sum_equality(b, problem)
    M, r0 = torque_ratio_rows(problem, n)
    limit = 1.0 - TORQUE_MARGIN
    b.add_inequality("torque_limits", M, -limit - r0, limit - r0)
    add_grasp_constraints(b, problem, settings, internal_rows)
    b.add_least_squares_full(M, -r0, settings.effort_weight)
    b.add_diagonal(slice(0, n), settings.regularization / f_ref**2)
    return b.build()


class WeldQP:
    """The allocation QP of a team on welds, rewritten in place every tick into arrays
    allocated once (:attr:`live`): the rows and costs of :func:`allocation_problem` or
    (``peak_weight`` set) :func:`~coop_qp.allocators.qp_minimax.minimax_problem`, from the
    same formulas (:func:`torque_ratio_rows`, :func:`grasp_wrench_map`, the package's
    internal-wrench projector), without the generic builder's per-tick assembly. The tests
    compare it with those builders.

    Args:
        dofs: joints per arm.
        keep: the bounded rows of the internal-wrench projector (empty: no bounds).
        effort_weight: ``w_e`` [-]; regularization: ``eps`` [-].
        peak_weight: ``w_t`` of the minimax variant (None: the effort QP).
    """

    def __init__(
        self,
        dofs: list[int],
        keep: np.ndarray,
        effort_weight: float,
        regularization: float,
        peak_weight: float | None = None,
    ) -> None:
        N, nJ = len(dofs), int(sum(dofs))
        self.n_shares = ns = 6 * N
        self.minimax = peak_weight is not None
        n = ns + 1 if self.minimax else ns
        self.keep = keep
        self.weights = (effort_weight, regularization)
        n_t = 2 * nJ if self.minimax else nJ
        self.H, self.g = np.zeros((n, n)), np.zeros(n)
        self.A, self.b = np.zeros((6, n)), np.zeros(6)
        self.C = np.zeros((n_t + keep.size, n))
        self.l, self.u = np.zeros(n_t + keep.size), np.zeros(n_t + keep.size)
        self.lb, self.ub = np.full(n, -INF), np.full(n, INF)
        blocks = [Block("torque_limits", 0, nJ)]
        if self.minimax:
            assert peak_weight is not None
            self.H[ns, ns] = 2.0 * regularization
            self.g[ns] = peak_weight
            self.C[:nJ, ns] = -1.0
            self.C[nJ:n_t, ns] = 1.0
            self.l[:nJ] = -INF
            self.u[nJ:n_t] = INF
            self.lb[ns], self.ub[ns] = 0.0, 1.0 - TORQUE_MARGIN
            blocks = [Block("peak_upper", 0, nJ), Block("peak_lower", nJ, n_t)]
        if keep.size:
            blocks.append(Block("internal_wrench", n_t, n_t + keep.size, Priority.INTERNAL_WRENCH))
        self.n_joints = nJ
        variables = share_blocks(N) + ((Block("t", ns, n),) if self.minimax else ())
        self.live = QPProblem(
            H=self.H, g=self.g, A=self.A, b=self.b, C=self.C, l=self.l, u=self.u,
            lb=self.lb, ub=self.ub, eq_blocks=(Block("tracking", 0, 6, Priority.TRACKING),),
            in_blocks=tuple(blocks), variables=variables,
        )  # fmt: skip

    def update(
        self, problem: AllocationProblem, internal_margin: float, bounds: tuple[float, float]
    ) -> None:
        """Rewrite :attr:`live` for ``problem``; ``bounds`` the internal force [N] and moment
        [N m] bounds before the margin ``internal_margin`` [-]."""
        ns, nJ, n = self.n_shares, self.n_joints, self.g.size
        w, eps = self.weights
        f_ref = max(float(np.linalg.norm(problem.F_o[:3])), 1.0)
        self.A[:, :ns] = np.tile(np.eye(6) / f_ref, problem.n_arms)
        self.b[:] = problem.F_o / f_ref
        M, r0 = torque_ratio_rows(problem, n)
        H = 2.0 * M.T @ (w * M)
        self.H[:ns, :ns] = 0.5 * (H[:ns, :ns] + H[:ns, :ns].T)
        self.H[np.arange(ns), np.arange(ns)] += 2.0 * eps / f_ref**2
        self.g[:ns] = 2.0 * (w * M[:, :ns]).T @ r0
        limit = 1.0 - TORQUE_MARGIN
        self.C[:nJ, :ns] = M[:, :ns]
        if self.minimax:
            self.C[nJ : 2 * nJ, :ns] = M[:, :ns]
            self.u[:nJ] = -r0
            self.l[nJ : 2 * nJ] = -r0
            k = 2 * nJ
        else:
            self.l[:nJ] = -limit - r0
            self.u[:nJ] = limit - r0
            k = nJ
        if self.keep.size:
            keep = 1.0 - internal_margin
            P = non_squeezing_projector(np.asarray(problem.grasp_points, dtype=float))
            R = (
                P[self.keep]
                / internal_scales(problem.n_arms, keep * bounds[0], keep * bounds[1])[
                    self.keep, None
                ]
            )
            shift, offset = grasp_wrench_map(problem, ns)
            self.C[k:, :ns] = R @ shift
            c = -R @ offset
            self.l[k:] = c - 1.0
            self.u[k:] = c + 1.0


class GraspQPAllocator(Allocator):
    """An allocation solved as one QP per tick over the stacked shares (its first ``6N``
    variables), with a persistent relaxing solver (DAQP by default, called directly); if no
    level solves, alpha's allocation is returned and the tick counts as failed. Subclasses
    say which QP (:meth:`qp`) and, on welds, its preallocated form (:meth:`weld_qp`).

    Attributes:
        weld_ticks: the ticks whose QP :class:`WeldQP` built (the others: :meth:`qp`)."""

    contact_squeeze = False  # the cones set the squeeze

    def __init__(self, settings: GraspLimits) -> None:
        self.settings = settings
        s = self.settings
        self.solver = RelaxingSolver(lambda: make_direct_solver(s.solver, s.tolerances))
        self._fallback = AlphaAllocator()
        self._rows: np.ndarray | None = None  # fixed at the first call: the QP keeps its size
        self._weld: WeldQP | None = None
        self.weld_ticks = 0

    def qp(self, problem: AllocationProblem, internal_rows: np.ndarray) -> QPProblem:
        """This tick's QP; ``internal_rows`` are the bounded rows of the internal projector."""
        raise NotImplementedError

    def weld_qp(self, problem: AllocationProblem, internal_rows: np.ndarray) -> WeldQP | None:
        """A :class:`WeldQP` for this team (built once), or None: :meth:`qp` builds each tick."""
        return None

    def _problem(self, problem: AllocationProblem) -> QPProblem:
        assert self._rows is not None
        if problem.has_contacts:
            return self.qp(problem, self._rows)
        s = self.settings
        dofs = [J.shape[1] for J in problem.jacobians]
        weld = self._weld
        if weld is None or weld.n_shares != 6 * problem.n_arms or weld.n_joints != sum(dofs):
            weld = self._weld = self.weld_qp(problem, self._rows)
        if weld is None or s.internal_force is None or s.internal_moment is None:
            return self.qp(problem, self._rows)
        margin = s.internal_margin
        if margin is None:
            margin = INTERNAL_MARGIN_DRY_FRICTION if problem.dry_friction else 0.0
        weld.update(problem, margin, (s.internal_force, s.internal_moment))
        self.weld_ticks += 1
        return weld.live

    def allocate(self, problem: AllocationProblem) -> Allocation:
        if self._rows is None:
            self._rows = independent_rows(non_squeezing_projector(problem.grasp_points))
        result = self.solver.solve(self._problem(problem))
        info = {
            "qp_iterations": float(result.iterations),
            "qp_solve_time_us": result.solve_time_us,
            "qp_relaxed": float(result.level > 0),
            "qp_failed": float(not result.found),
        }
        if not result.found:
            fallback = self._fallback.allocate(problem)
            return Allocation(wrenches=fallback.wrenches, alpha=fallback.alpha, info=info)
        x = result.solution.x
        return Allocation(
            wrenches=x[: 6 * problem.n_arms].reshape(problem.n_arms, 6).copy(), info=info
        )


class QPAllocator(GraspQPAllocator):
    """Effort-minimizing allocation under torque limits and internal-wrench bounds.

    Args:
        settings: weights, bounds and solver; defaults are what ``allocator = "qp"`` uses.
    """

    name = "qp"
    settings: QPAllocatorSettings

    def __init__(self, settings: QPAllocatorSettings | None = None) -> None:
        super().__init__(settings or QPAllocatorSettings())

    def qp(self, problem: AllocationProblem, internal_rows: np.ndarray) -> QPProblem:
        return allocation_problem(problem, self.settings, internal_rows)

    def weld_qp(self, problem: AllocationProblem, internal_rows: np.ndarray) -> WeldQP:
        s = self.settings
        dofs = [J.shape[1] for J in problem.jacobians]
        return WeldQP(dofs, internal_rows, s.effort_weight, s.regularization)
