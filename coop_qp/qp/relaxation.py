"""Relaxation of infeasible QPs with slacks, in a fixed priority order.

Near the torque limits a QP can be infeasible: the internal-wrench bounds, the joint
limits or (minimax variant) the tracking equality ask for more than the torque limits
allow. The controller must not crash; it relaxes constraints, lowest priority first
(:class:`~coop_qp.qp.problem.Priority`):

1. ``SQUEEZE``: the equality to a desired internal force;
2. ``TRACKING``: the object acceleration task, where it is a constraint (in the weighted
   QP it is a cost and always gives way first);
3. ``INTERNAL_WRENCH``: bounds on the internal wrench;
4. ``JOINT_LIMITS``: joint position and velocity limits (as acceleration bounds).

The dynamics, the rigid grasps and the torque limits never give way.

The hard problem is solved first. If it fails, level k adds a slack ``s`` to every row of
the blocks of the first k priorities (``A x + s = b``, ``l <= C x + s <= u``) with the cost
``w_r |s|^2``, ``w_r = slack_weight * 10^r`` growing with the priority rank ``r``, and is
solved; the first level that solves is kept. Each level has its own persistent solver
(its dimensions differ). Rows are scaled so that a slack of 1 is a whole bound's worth.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from coop_qp.qp.problem import INF, Block, Priority, QPProblem, QPSolution
from coop_qp.qp.solver import QPSolver

RELAXATION_ORDER: tuple[Priority, ...] = (
    Priority.SQUEEZE,
    Priority.TRACKING,
    Priority.INTERNAL_WRENCH,
    Priority.JOINT_LIMITS,
)
SLACK_WEIGHT = 1e5  # cost of a slack of one (scaled) unit at the first priority
VIOLATION_TOL = 1e-6  # a slack above this (scaled units) is reported as a relaxation


def with_slacks(
    problem: QPProblem, priorities: Sequence[Priority], weight: float = SLACK_WEIGHT
) -> QPProblem:
    """``problem`` with a slack variable on every row of the blocks of ``priorities``.

    The slacks are appended after the original variables as one block per relaxed
    constraint block, named ``"slack:<block name>"``.
    """
    rank = {p: k for k, p in enumerate(RELAXATION_ORDER)}
    eq_rows: list[np.ndarray] = []
    in_rows: list[np.ndarray] = []
    weights: list[np.ndarray] = []
    names: list[tuple[str, int]] = []
    for blocks, rows in ((problem.eq_blocks, eq_rows), (problem.in_blocks, in_rows)):
        for b in blocks:
            if b.priority in priorities and b.size:
                rows.append(np.arange(b.start, b.stop))
                weights.append(np.full(b.size, weight * 10.0 ** rank.get(b.priority, 0)))
                names.append((b.name, b.size))
    n, n_e = problem.n, sum(r.size for r in eq_rows)
    n_s = n_e + sum(r.size for r in in_rows)
    if n_s == 0:
        return problem
    H = np.zeros((n + n_s, n + n_s))
    H[:n, :n] = problem.H
    H[n:, n:] = np.diag(2.0 * np.concatenate(weights))
    A = np.zeros((problem.n_eq, n + n_s))
    A[:, :n] = problem.A
    if eq_rows:
        idx = np.concatenate(eq_rows)
        A[idx, n + np.arange(n_e)] = 1.0
    C = np.zeros((problem.n_in, n + n_s))
    C[:, :n] = problem.C
    if in_rows:
        idx = np.concatenate(in_rows)
        C[idx, n + n_e + np.arange(n_s - n_e)] = 1.0
    variables = list(problem.variables)
    start = n
    for name, size in names:
        variables.append(Block(f"slack:{name}", start, start + size))
        start += size
    return replace(
        problem,
        H=H,
        g=np.concatenate([problem.g, np.zeros(n_s)]),
        A=A,
        C=C,
        lb=np.concatenate([problem.lb, np.full(n_s, -INF)]),
        ub=np.concatenate([problem.ub, np.full(n_s, INF)]),
        variables=tuple(variables),
    )


@dataclass(frozen=True)
class RelaxedSolution:
    """The outcome of :meth:`RelaxingSolver.solve`.

    Attributes:
        solution: the accepted solution (``x`` trimmed to the original variables), or the
            last failed attempt.
        level: 0 if the hard problem solved, k if the k-th relaxation did, -1 if none did.
        relaxed: names of the blocks whose slacks are non-zero (violated constraints).
        allowed: the priorities given slacks at the accepted level.
        attempts: solutions of every attempt, in order.
    """

    solution: QPSolution
    level: int
    relaxed: tuple[str, ...]
    allowed: tuple[Priority, ...]
    attempts: tuple[QPSolution, ...]

    @property
    def found(self) -> bool:
        return self.level >= 0

    @property
    def iterations(self) -> int:
        return sum(a.iterations for a in self.attempts)

    @property
    def solve_time_us(self) -> float:
        return sum(a.solve_time_us for a in self.attempts)


class RelaxingSolver:
    """Solve the hard problem, then relax in :data:`RELAXATION_ORDER` until one solves.

    Args:
        factory: makes one persistent solver per relaxation level.
        slack_weight: cost of a unit slack at the first priority.
    """

    def __init__(self, factory: Callable[[], QPSolver], slack_weight: float = SLACK_WEIGHT) -> None:
        self.factory = factory
        self.slack_weight = slack_weight
        self._solvers: dict[tuple[Priority, ...], QPSolver] = {}

    def _solver(self, key: tuple[Priority, ...]) -> QPSolver:
        if key not in self._solvers:
            self._solvers[key] = self.factory()
        return self._solvers[key]

    def solve(self, problem: QPProblem) -> RelaxedSolution:
        first = self._solver(()).solve(problem)
        if first.found:
            return RelaxedSolution(first, 0, (), (), (first,))
        present = {b.priority for b in (*problem.eq_blocks, *problem.in_blocks) if b.size}
        levels = [p for p in RELAXATION_ORDER if p in present]
        attempts = [first]
        n = problem.n
        for k in range(1, len(levels) + 1):
            allowed = tuple(levels[:k])
            relaxed_problem = with_slacks(problem, allowed, self.slack_weight)
            sol = self._solver(allowed).solve(relaxed_problem)
            attempts.append(sol)
            if not sol.found:
                continue
            violated = tuple(
                v.name.removeprefix("slack:")
                for v in relaxed_problem.variables
                if v.name.startswith("slack:")
                and float(np.max(np.abs(sol.x[v.rows]), initial=0.0)) > VIOLATION_TOL
            )
            trimmed = replace(
                sol,
                x=sol.x[:n],
                z_box=sol.z_box[:n],
                relaxed=violated,
            )
            return RelaxedSolution(trimmed, k, violated, allowed, tuple(attempts))
        return RelaxedSolution(attempts[-1], -1, (), (), tuple(attempts))
