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
from coop_qp.models.grasp import non_squeezing_projector
from coop_qp.qp.builder import ProblemBuilder
from coop_qp.qp.cooperative.constraints import internal_scales
from coop_qp.qp.cooperative.contact_constraints import (
    ConeSettings,
    add_friction_cones,
    add_pad_centring,
)
from coop_qp.qp.cooperative.model import independent_rows
from coop_qp.qp.problem import Block, Priority, QPProblem
from coop_qp.qp.relaxation import RelaxingSolver
from coop_qp.qp.solver import Backend, Tolerances, make_solver
from coop_qp.spatial import wrench_shift

# The torque rows are tightened by this fraction of the limit, so that a solution within
# the solver's tolerance is never counted as over the limit.
TORQUE_MARGIN = 1e-7


@dataclass(frozen=True)
class QPAllocatorSettings:
    """Settings of :class:`QPAllocator` (the registry builds it with these defaults).

    Attributes:
        effort_weight: weight of ``sum (tau/taubar)^2`` [-].
        regularization: weight of ``|F / f_ref|^2`` [-], ``f_ref = max(|F_o|, 1 N)``.
        internal_force: bound on each internal force component [N] (None: off).
        internal_moment: bound on each internal moment component [N m].
        cones: friction grasps: minimum/maximum normal force and margin.
        pad_centring: friction grasps: weight of the pads' moments [-].
        solver: backend.
        tolerances: solver tolerances.
    """

    effort_weight: float = 1.0
    regularization: float = 1e-8
    internal_force: float | None = 20.0
    internal_moment: float | None = 5.0
    cones: ConeSettings = field(default_factory=ConeSettings)
    pad_centring: float = 1.0
    solver: Backend = Backend.PROXQP
    tolerances: Tolerances = field(default_factory=Tolerances)


def allocation_problem(
    problem: AllocationProblem,
    settings: QPAllocatorSettings,
    internal_rows: np.ndarray | None = None,
) -> QPProblem:
    """The allocation QP of one tick (module docstring); ``internal_rows`` are the bounded
    rows of the internal-wrench projector (default :func:`independent_rows`)."""
    n_arms = problem.n_arms
    n = 6 * n_arms
    F = [slice(6 * i, 6 * i + 6) for i in range(n_arms)]
    b = ProblemBuilder(n, tuple(Block(f"F_o:{i}", s.start, s.stop) for i, s in enumerate(F)))
    f_ref = max(float(np.linalg.norm(problem.F_o[:3])), 1.0)
    S = np.zeros((6, n))
    for sl in F:
        S[:, sl] = np.eye(6) / f_ref
    b.add_equality("tracking", S, problem.F_o / f_ref, Priority.TRACKING)
    bases = problem.base_torques or tuple(np.zeros(J.shape[1]) for J in problem.jacobians)
    rows, lo, hi, t_rows, t0 = [], [], [], [], []
    for i, (J, limit, base) in enumerate(
        zip(problem.jacobians, problem.torque_limits, bases, strict=True)
    ):
        s = 1.0 / np.asarray(limit, dtype=float)
        M = np.zeros((J.shape[1], n))
        M[:, F[i]] = s[:, None] * J.T
        rows.append(M)
        lo.append(-(1.0 - TORQUE_MARGIN) - s * base)
        hi.append((1.0 - TORQUE_MARGIN) - s * base)
        t_rows.append(M)
        t0.append(s * base)
    b.add_inequality("torque_limits", np.vstack(rows), np.concatenate(lo), np.concatenate(hi))
    pts = np.asarray(problem.grasp_points, dtype=float)
    shift = np.zeros((n, n))  # F_c = shift (F_o,stack - own): grasp wrenches about p_i
    own = np.zeros(n)
    for i in range(n_arms):
        shift[F[i], F[i]] = wrench_shift(problem.point - pts[i])
        own[F[i]] = problem.own_wrenches[i]
    if problem.has_contacts:
        weight = max(float(np.linalg.norm(problem.load_wrench[:3])), 1.0)
        args = (shift, -shift @ own, problem.pads, problem.grasp_rotations)
        add_friction_cones(b, *args, settings.cones, weight)
        add_pad_centring(b, *args, settings.pad_centring, weight)
    elif settings.internal_force is not None and settings.internal_moment is not None:
        P = non_squeezing_projector(pts)
        R = P / internal_scales(n_arms, settings.internal_force, settings.internal_moment)[:, None]
        keep = independent_rows(P) if internal_rows is None else internal_rows
        M = R[keep] @ shift
        c = M @ own
        ones = np.ones(keep.size)
        b.add_inequality("internal_wrench", M, c - ones, c + ones, Priority.INTERNAL_WRENCH)
    b.add_least_squares_full(np.vstack(t_rows), -np.concatenate(t0), settings.effort_weight)
    b.add_diagonal(slice(0, n), settings.regularization / f_ref**2)
    return b.build()


class QPAllocator(Allocator):
    """Effort-minimizing allocation under torque limits and internal-wrench bounds.

    Args:
        settings: weights, bounds and solver; defaults are what ``allocator = "qp"`` uses.
    """

    name = "qp"
    contact_squeeze = False  # the cones set the squeeze

    def __init__(self, settings: QPAllocatorSettings | None = None) -> None:
        self.settings = settings or QPAllocatorSettings()
        s = self.settings
        self.solver = RelaxingSolver(lambda: make_solver(s.solver, s.tolerances))
        self._fallback = AlphaAllocator()
        self._rows: np.ndarray | None = None  # fixed at the first call: the QP keeps its size

    def allocate(self, problem: AllocationProblem) -> Allocation:
        if self._rows is None:
            self._rows = independent_rows(non_squeezing_projector(problem.grasp_points))
        qp = allocation_problem(problem, self.settings, self._rows)
        result = self.solver.solve(qp)
        info = {
            "qp_iterations": float(result.iterations),
            "qp_solve_time_us": result.solve_time_us,
            "qp_relaxed": float(result.level > 0),
            "qp_failed": float(not result.found),
        }
        if not result.found:
            fallback = self._fallback.allocate(problem)
            return Allocation(wrenches=fallback.wrenches, alpha=fallback.alpha, info=info)
        return Allocation(wrenches=result.solution.x.reshape(problem.n_arms, 6).copy(), info=info)
