"""DAQP called directly (``daqp.solve``), without qpsolvers, behind the checked interface.

DAQP is a dual active-set solver: on the QPs of one control tick (tens of variables and
rows, a few active constraints) it finishes in a handful of iterations, and its own setup
and solve take microseconds; the Python call is most of its cost. Through qpsolvers the
same solve costs 70-110 us more per call (conversions, checks, a ``Solution`` object). The
rows are passed as DAQP wants them: box bounds first (where the problem has any), then the
equalities (``sense`` 5: always active), then the two-sided inequalities; multipliers come
back in the same order, ``H x + g + A^T y + C^T z + z_box = 0`` (ProxQP's convention).
Every answer still goes through the KKT acceptance check (:func:`coop_qp.qp.problem.kkt_residuals`).

Time budget: DAQP's iteration cap is set to the iterations that fit in the time left before
the deadline (from its measured time per iteration), never below
:data:`MIN_ITERATIONS`, as ProxQP's caps are, not its wall-clock ``time_limit``; a solve
that starts past the deadline still gets those iterations. So the operating system taking
the processor away for a millisecond, before or during a tick's solve of tens of
microseconds, does not fail the tick on a loaded machine (measured: skipping such a solve
failed 1 tick in 2500 of a closed-loop run, intermittently).
"""

from __future__ import annotations

import time

import numpy as np

from coop_qp.exceptions import SolverError
from coop_qp.qp.problem import QPProblem, QPSolution
from coop_qp.qp.solver import (
    BACKEND_SETTINGS,
    Backend,
    QPSolver,
    Tolerances,
    _checked,
    make_solver,
)

DAQP_INF = 1e30  # DAQP's own infinity: larger bounds are dropped
EQUALITY = 5  # DAQP sense: active and immutable
ITERATION_LIMIT = 1000  # DAQP's default iteration cap
MIN_ITERATIONS = 50  # a started solve always gets these (~1 us each on two arms)
_SOLVED = (1, 2)  # optimal, soft optimal
_ITERATION_LIMIT_REACHED = -4


class DaqpSolver(QPSolver):
    """``daqp.solve`` on each problem, cold (no warm start; it needs none at these sizes)."""

    backend = Backend.DAQP
    seconds_per_iteration = 1e-6  # ~1 us per active-set iteration on two Pandas

    def __init__(self, tolerances: Tolerances | None = None) -> None:
        super().__init__(tolerances)
        try:
            import daqp
        except ImportError:
            raise SolverError(
                "QP backend 'daqp' is not installed (coop_qp depends on it). Install it "
                "with 'pip install daqp'."
            ) from None

        self._solve = daqp.solve
        self._settings = BACKEND_SETTINGS[Backend.DAQP]
        self._dims: tuple[int, int, int, bool] | None = None
        self._sec_per_iter = 1e-6  # running estimate [s] (budgeted iteration caps)

    def _iteration_cap(self, now: float) -> int:
        """The iterations that fit before :attr:`deadline` (at least
        :data:`MIN_ITERATIONS`), DAQP's default without one; :attr:`iteration_cap` where set."""
        if self.iteration_cap is not None:
            return min(ITERATION_LIMIT, max(self.iteration_cap, MIN_ITERATIONS))
        if self.deadline is None:
            return ITERATION_LIMIT
        fits = int((self.deadline - now) / self._sec_per_iter)
        return min(ITERATION_LIMIT, max(fits, MIN_ITERATIONS))

    def _layout(self, p: QPProblem) -> None:
        """Preallocate the stacked rows for ``p``'s dimensions (the senses never change)."""
        n, n_eq, n_in, box = p.n, p.n_eq, p.n_in, p.has_box
        k = n if box else 0
        self._k = k
        self._Ab = np.zeros((n_eq + n_in, n))
        self._bu = np.zeros(k + n_eq + n_in)
        self._bl = np.zeros(k + n_eq + n_in)
        self._sense = np.zeros(k + n_eq + n_in, dtype=np.int32)
        self._sense[k : k + n_eq] = EQUALITY
        self._dims = (n, n_eq, n_in, box)

    def solve(self, problem: QPProblem) -> QPSolution:
        p = problem
        start = time.perf_counter()
        n, n_eq, n_in = p.n, p.n_eq, p.n_in
        if self._dims != (n, n_eq, n_in, p.has_box):
            self._layout(p)
        k = self._k
        Ab, bu, bl = self._Ab, self._bu, self._bl
        Ab[:n_eq] = p.A
        Ab[n_eq:] = p.C
        if k:
            bu[:k], bl[:k] = p.ub, p.lb
        bu[k : k + n_eq] = p.b
        bl[k : k + n_eq] = p.b
        bu[k + n_eq :] = p.u
        bl[k + n_eq :] = p.l
        np.minimum(bu, DAQP_INF, out=bu)
        np.maximum(bl, -DAQP_INF, out=bl)
        cap = self._iteration_cap(start)
        try:
            x, _, flag, info = self._solve(
                p.H, p.g, Ab, bu, bl, self._sense, iter_limit=cap, **self._settings
            )
        except Exception as exc:  # noqa: BLE001 - any backend error is a failed solve
            z0 = np.zeros(n)
            return _checked(p, z0, np.zeros(n_eq), np.zeros(n_in), z0, False,
                            f"daqp raised {type(exc).__name__}: {exc}", 0,
                            time.perf_counter() - start, self.tolerances)  # fmt: skip
        solved = flag in _SOLVED
        seconds = time.perf_counter() - start
        iterations = info["iterations"]
        self.cut = flag == _ITERATION_LIMIT_REACHED and cap < ITERATION_LIMIT
        if iterations > 0:  # one preempted solve may at most double the estimate
            # DAQP's own solve time: its setup (one factorization) is paid once per call
            per = min(info["solve_time"] / iterations, 2.0 * self._sec_per_iter)
            self._sec_per_iter = max(0.5 * self._sec_per_iter + 0.5 * per, 1e-8)
        lam = info["lam"]  # a fresh array per call: views of it are owned by the solution
        return _checked(
            p,
            x,
            lam[k : k + n_eq],
            lam[k + n_eq :],
            lam[:k] if k else np.zeros(n),
            solved,
            "solved" if solved else f"daqp exit flag {flag}",
            iterations,
            seconds,
            self.tolerances,
        )


def stage_backends(choice: Backend, minimax: bool) -> tuple[Backend, Backend]:
    """``(hard stage, relaxation stages)`` backends of a relaxing QP controller.

    ``AUTO`` picks where each solver wins (docs/performance.md): DAQP for the hard QP (a dual
    active-set solver finishes the tick's QP in a few iterations; its cost is one
    factorization of ``H``); for the least-violation stages (semi-definite, nearly linear
    programs) ProxQP for ``qp``, DAQP for ``qp_minimax`` (``minimax``: its relaxed ticks are
    frequent near the limits, DAQP solves their stages in 2-30 iterations where ProxQP ran
    to its cap, and ProxQP retries a stage DAQP fails). Any other choice runs every stage."""
    if choice is Backend.AUTO:
        return Backend.DAQP, (Backend.DAQP if minimax else Backend.PROXQP)
    return choice, choice


def make_direct_solver(backend: Backend | str, tolerances: Tolerances | None = None) -> QPSolver:
    """:func:`coop_qp.qp.solver.make_solver`, with DAQP called directly (:class:`DaqpSolver`)
    instead of through qpsolvers."""
    if backend is Backend.DAQP or backend == Backend.DAQP.value:
        return DaqpSolver(tolerances)
    return make_solver(backend, tolerances)
