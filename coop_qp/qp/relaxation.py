"""Relaxation of infeasible QPs, in a fixed priority order, by least violation.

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

The hard problem is solved first. If it fails, the relaxable rows give way by least
violation, one priority at a time from the highest down (rows are scaled, so violations
are in meaningful units). A slack ``s`` on a row reads ``A x + s = b`` or
``l <= C x + s <= u``. The stage of priority ``r`` minimizes ``|s_r|^2`` subject to

* the hard rows, and the rows of the higher priorities that did not need to give way
  (no slack: they stay exact);
* the rows of the higher priorities that did give way, with their slack anchored at its
  least violation ``s*`` by ``W |s - s*|^2`` (``W = 1e4``);
* the rows of the lower priorities with free slacks (cost ``mu |s|^2``).

So a row gives way only if every point that keeps the rows above it also violates it,
and only about as far as needed. The last stage optimizes the original cost with the
same anchored slacks ("best near the least violation"). Every stage is feasible when
the hard rows are, and well conditioned: boxing each slack within its least violation
instead (exact in principle) leaves a feasible set so thin that ProxQP declares it
infeasible, and a single penalty with weights 1e13 leaves no solver converging. If the
last stage fails, the last least-violation point is used: it meets every hard row,
torque limits included. Each stage keeps its own persistent solver.

Fewer stages, same answer: the stage of the lowest priority present is solved first, with
every higher priority exact. If it solves, a point keeps all the higher rows, so each
higher stage would find no violation and give nothing way: they are skipped, and the
answer is the one of the full sequence (a relaxed tick of ``qp_minimax``, the tracking
giving way, costs three solves instead of five). If it does not, the full sequence runs.

Budget, one of two kinds per solver:

* an iteration budget (``iteration_budget``, in seconds of nominal solver work): every
  stage's iterations are charged at their solver's
  :attr:`~coop_qp.qp.solver.QPSolver.seconds_per_iteration`, each stage may run what is
  left (:attr:`~coop_qp.qp.solver.QPSolver.iteration_cap`) and none starts once it is
  spent. It does not depend on the machine's speed or load: a run's result is the same on
  any machine. A deadline passed to :meth:`RelaxingSolver.solve` is then ignored.
* a deadline (wall time): every stage's solver bounds its iterations to the time left
  (:attr:`~coop_qp.qp.solver.QPSolver.deadline`) and no stage starts after it.

Either way, once it binds, the answer is the best one accepted so far (the last
least-violation point, level 2) or none (level -1: the controller's documented fallback),
and ``budget_exceeded`` is set. Without a budget, or when a tick fits in it, nothing changes.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from coop_qp.qp.problem import INF, Block, Priority, QPProblem, QPSolution
from coop_qp.qp.solver import FallbackSolver, ProxQPSolver, QPSolver

RELAXATION_ORDER: tuple[Priority, ...] = (
    Priority.SQUEEZE,
    Priority.TRACKING,
    Priority.INTERNAL_WRENCH,
    Priority.JOINT_LIMITS,
    Priority.FRICTION_CONE,
)
REGULARIZATION = 1e-10  # mu on x and on the free slacks: keeps every stage strictly convex
ANCHOR_WEIGHT = 1e4  # W: holds a given-way row at its least violation in later stages
VIOLATION_TOL = 1e-5  # a slack above this (scaled units) counts as a violated row


@dataclass(frozen=True)
class SlackSet:
    """Slack variables on some rows: ``eq`` rows of ``A`` then ``ineq`` rows of ``C``,
    with the quadratic weight and the anchor of each (cost ``w (s - anchor)^2``)."""

    eq: np.ndarray
    ineq: np.ndarray
    weight: np.ndarray
    anchor: np.ndarray

    @property
    def size(self) -> int:
        return int(self.eq.size + self.ineq.size)


def with_slacks(problem: QPProblem, slacks: SlackSet, H: np.ndarray, g: np.ndarray) -> QPProblem:
    """``problem``'s rows with the slacks of ``slacks`` appended to the variables, cost
    ``1/2 x^T H x + g^T x + sum w (s - anchor)^2``."""
    n, k = problem.n, slacks.size
    n_e = slacks.eq.size
    Hs = np.zeros((n + k, n + k))
    Hs[:n, :n] = H
    Hs[np.arange(n, n + k), np.arange(n, n + k)] = 2.0 * slacks.weight
    A = np.zeros((problem.n_eq, n + k))
    A[:, :n] = problem.A
    A[slacks.eq, n + np.arange(n_e)] = 1.0
    C = np.zeros((problem.n_in, n + k))
    C[:, :n] = problem.C
    C[slacks.ineq, n + n_e + np.arange(k - n_e)] = 1.0
    return replace(
        problem,
        H=Hs,
        g=np.concatenate([g, -2.0 * slacks.weight * slacks.anchor]),
        A=A,
        C=C,
        lb=np.concatenate([problem.lb, np.full(k, -INF)]),
        ub=np.concatenate([problem.ub, np.full(k, INF)]),
        variables=problem.variables + (Block("slacks", n, n + k),),
    )


def relaxable_rows(problem: QPProblem) -> dict[Priority, tuple[np.ndarray, np.ndarray]]:
    """Per relaxable priority present, its ``(eq rows, ineq rows)``."""
    out: dict[Priority, tuple[np.ndarray, np.ndarray]] = {}
    for p in RELAXATION_ORDER:
        eq = [np.arange(b.start, b.stop) for b in problem.eq_blocks if b.priority is p]
        ineq = [np.arange(b.start, b.stop) for b in problem.in_blocks if b.priority is p]
        if any(r.size for r in eq + ineq):
            out[p] = (_cat(eq), _cat(ineq))
    return out


def _cat(rows: list[np.ndarray]) -> np.ndarray:
    return np.concatenate(rows) if rows else np.zeros(0, dtype=int)


@dataclass(frozen=True)
class RelaxedSolution:
    """The outcome of :meth:`RelaxingSolver.solve`.

    Attributes:
        solution: the accepted solution (``x`` over the original variables), or the last
            failed attempt.
        level: 0: the hard problem solved; 1: relaxed (best near the least violation);
            2: the least-violation point (the last stage failed); -1: nothing solved.
        relaxed: names of the blocks with a row that gave way.
        violation: the largest violation of each relaxable block (scaled units).
        attempts: every solve of this tick, in order.
        priorities: the priorities of the blocks in ``relaxed``.
        budget_exceeded: a stage was cut short or skipped by the time budget.
    """

    solution: QPSolution
    level: int
    relaxed: tuple[str, ...]
    violation: dict[str, float]
    attempts: tuple[QPSolution, ...]
    priorities: tuple[Priority, ...] = ()
    budget_exceeded: bool = False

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
    """Solve the hard problem; if it fails, relax by least violation (module docstring).

    Args:
        factory: makes one persistent solver per stage.
        hard_factory: makes the hard stage's solver (None: ``factory``).
        iteration_budget: nominal solver work per tick [s], counted in iterations (module
            docstring); None: the deadline given to :meth:`solve`, if any.

    Attributes:
        lowest_first: try the lowest priority's stage alone first (module docstring; the
            tests turn it off to compare with the full sequence).
    """

    def __init__(
        self,
        factory: Callable[[], QPSolver],
        hard_factory: Callable[[], QPSolver] | None = None,
        iteration_budget: float | None = None,
    ) -> None:
        if iteration_budget is not None and not iteration_budget > 0:
            raise ValueError(
                f"iteration_budget must be a positive time [s] of nominal solver work, got "
                f"{iteration_budget!r}; None: no iteration budget."
            )
        self.factory = factory
        self.hard_factory = hard_factory
        self.iteration_budget = iteration_budget
        self._solvers: dict[str, QPSolver] = {}
        self._deadline: float | None = None
        self._left = 0.0  # [s] of nominal work left in this tick's iteration budget
        self._cut = False
        self.lowest_first = True

    def _solver(self, key: str) -> QPSolver:
        if key not in self._solvers:
            make = self.factory
            if key == "hard" and self.hard_factory is not None:
                make = self.hard_factory
            solver = make()
            parts = (
                (solver.primary, solver.secondary)
                if isinstance(solver, FallbackSolver)
                else (solver,)
            )
            for part in parts:
                if key.startswith("least") and isinstance(part, ProxQPSolver):
                    # Nearly linear programs: ProxQP's duality-gap test would run them to
                    # max_iter; the KKT check (complementarity) judges the answer instead.
                    part.check_duality_gap = False
            self._solvers[key] = solver
        return self._solvers[key]

    def _stage(self, key: str, problem: QPProblem) -> QPSolution:
        solver = self._solver(key)
        if self.iteration_budget is not None:
            per = solver.seconds_per_iteration
            solver.deadline = None
            solver.iteration_cap = max(int(self._left / per), 0)
            sol = solver.solve(problem)
            self._left -= solver.work(sol)
        else:
            solver.deadline = self._deadline
            sol = solver.solve(problem)
            self._deadline = solver.deadline  # a solver's one-off build extends it
        self._cut = self._cut or solver.cut
        return sol

    def solve(self, problem: QPProblem, deadline: float | None = None) -> RelaxedSolution:
        """The hard problem's solution, else the relaxed one (module docstring).

        Args:
            problem: the QP of this tick.
            deadline: ``time.perf_counter()`` value by which to return (None: no budget).
        """
        self._deadline = None if self.iteration_budget is not None else deadline
        self._left = self.iteration_budget or 0.0
        self._cut = False
        result = self._solve(problem)
        if self._cut:
            result = replace(result, budget_exceeded=True)
        return result

    def _out_of_time(self) -> bool:
        if self.iteration_budget is not None:
            if self._left <= 0.0:
                self._cut = True
        elif self._deadline is not None and time.perf_counter() >= self._deadline:
            self._cut = True
        return self._cut

    def _solve(self, problem: QPProblem) -> RelaxedSolution:
        first = self._stage("hard", problem)
        if first.found:
            return RelaxedSolution(first, 0, (), {}, (first,))
        attempts = [first]
        rows = relaxable_rows(problem)
        if not rows or self._out_of_time():
            return RelaxedSolution(first, -1, (), {}, (first,))
        mu_H = 2.0 * REGULARIZATION * np.eye(problem.n)
        # Rows that gave way so far, with their least violation: (eq rows, ineq rows, s*).
        given: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        point: tuple[QPSolution, SlackSet] | None = None
        order = list(rows)
        stages = list(enumerate(order))  # run from the highest priority down
        complete = True  # every stage ran: the "best" stage follows
        if self.lowest_first and len(order) > 1:
            # The lowest priority alone first (module docstring): if it solves, no higher
            # stage has anything to give way, and only "best" follows.
            low = self._least(problem, rows, order, 0, given, mu_H)
            attempts.append(low[0])
            if low[0].found:
                point = low
                given += self._violated(problem, low, rows[order[0]])
                stages = []
            if self._out_of_time():
                stages, complete = [], False
        for r, _ in reversed(stages):
            sol, slacks = self._least(problem, rows, order, r, given, mu_H)
            attempts.append(sol)
            if not sol.found or self._out_of_time():
                if sol.found:
                    point = (sol, slacks)
                complete = False
                break
            point = (sol, slacks)
            given += self._violated(problem, point, rows[order[r]])
        if complete:
            slacks = _stack([(e, i, ANCHOR_WEIGHT, s) for e, i, s in given])
            best = self._stage("best", with_slacks(problem, slacks, problem.H, problem.g))
            attempts.append(best)
            if best.found:
                return self._result(problem, best, slacks, 1, attempts)
        if point is None:
            return RelaxedSolution(attempts[-1], -1, (), {}, tuple(attempts))
        return self._result(problem, point[0], point[1], 2, attempts)

    def _least(
        self,
        problem: QPProblem,
        rows: dict[Priority, tuple[np.ndarray, np.ndarray]],
        order: list[Priority],
        r: int,
        given: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
        mu_H: np.ndarray,
    ) -> tuple[QPSolution, SlackSet]:
        """The least-violation stage of ``order[r]``: its rows' slacks at weight 1, the lower
        priorities' free (weight mu), the given-way rows anchored; the rest exact."""
        eq_r, in_r = rows[order[r]]
        slacks = _stack(
            [(eq_r, in_r, 1.0, None)]
            + [(e, i, REGULARIZATION, None) for e, i in (rows[p] for p in order[:r])]
            + [(e, i, ANCHOR_WEIGHT, s) for e, i, s in given]
        )
        zero = np.zeros(problem.n)
        sol = self._stage(f"least:{order[r].name}", with_slacks(problem, slacks, mu_H, zero))
        return sol, slacks

    @staticmethod
    def _violated(
        problem: QPProblem,
        point: tuple[QPSolution, SlackSet],
        stage_rows: tuple[np.ndarray, np.ndarray],
    ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """The rows of a stage's own priority that gave way, with their slacks ``s*``
        (part 0 of the stack: its eq slacks lead the eq ones, its ineq ones the ineq ones)."""
        sol, slacks = point
        eq_r, in_r = stage_rows
        n = problem.n
        n_e = n + slacks.eq.size
        s = np.concatenate([sol.x[n : n + eq_r.size], sol.x[n_e : n_e + in_r.size]])
        hit = np.abs(s) > VIOLATION_TOL
        if not np.any(hit):
            return []
        return [(eq_r[hit[: eq_r.size]], in_r[hit[eq_r.size :]], s[hit])]

    @staticmethod
    def _result(
        problem: QPProblem,
        sol: QPSolution,
        slacks: SlackSet,
        level: int,
        attempts: list[QPSolution],
    ) -> RelaxedSolution:
        n = problem.n
        s = sol.x[n:]
        n_e = slacks.eq.size
        violation: dict[str, float] = {}
        names, priorities = [], []
        for blocks, rows, values in (
            (problem.eq_blocks, slacks.eq, s[:n_e]),
            (problem.in_blocks, slacks.ineq, s[n_e:]),
        ):
            for b in blocks:
                if b.priority not in RELAXATION_ORDER:
                    continue
                inside = (rows >= b.start) & (rows < b.stop)
                v = float(np.max(np.abs(values[inside]), initial=0.0))
                violation[b.name] = max(violation.get(b.name, 0.0), v)
                if v > VIOLATION_TOL and b.name not in names:
                    names.append(b.name)
                    if b.priority not in priorities:
                        priorities.append(b.priority)
        order = tuple(p for p in RELAXATION_ORDER if p in priorities)
        out = replace(sol, x=sol.x[:n], z_box=sol.z_box[:n], relaxed=tuple(names))
        return RelaxedSolution(out, level, tuple(names), violation, tuple(attempts), order)


def _stack(
    parts: list[tuple[np.ndarray, np.ndarray, float, np.ndarray | None]],
) -> SlackSet:
    """One :class:`SlackSet` from ``(eq rows, ineq rows, weight, anchor or None)`` parts;
    an anchor vector lists the eq rows' values then the ineq rows'."""
    eq, ineq, w_eq, w_in, a_eq, a_in = [], [], [], [], [], []
    for e, i, w, anchor in parts:
        a = np.zeros(e.size + i.size) if anchor is None else anchor
        eq.append(e)
        ineq.append(i)
        w_eq.append(np.full(e.size, w))
        w_in.append(np.full(i.size, w))
        a_eq.append(a[: e.size])
        a_in.append(a[e.size :])
    return SlackSet(
        eq=_cat(eq),
        ineq=_cat(ineq),
        weight=np.concatenate(w_eq + w_in) if parts else np.zeros(0),
        anchor=np.concatenate(a_eq + a_in) if parts else np.zeros(0),
    )
