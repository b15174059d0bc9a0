"""DAQP called directly (``daqp.solve``), without qpsolvers, behind the checked interface.

DAQP is a dual active-set solver: on the QPs of one control tick (tens of variables and
rows, a few active constraints) it finishes in a handful of iterations, and its own setup
and solve take microseconds; the Python call is most of its cost. Through qpsolvers the
same solve costs 70-110 us more per call (conversions, checks, a ``Solution`` object). The
rows are passed as DAQP wants them: box bounds first (where the problem has any), then the
equalities (``sense`` 5: always active), then the two-sided inequalities; multipliers come
back in the same order, ``H x + g + A^T y + C^T z + z_box = 0`` (ProxQP's convention).
Every answer still goes through the KKT acceptance check (:func:`coop_qp.qp.problem.kkt_residuals`).

Time budget: DAQP's ``time_limit`` [s] is set to the time left before the deadline; a solve
that starts past the deadline is not tried (``cut``), as for the qpsolvers backends.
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
_SOLVED = (1, 2)  # optimal, soft optimal


class DaqpSolver(QPSolver):
    """``daqp.solve`` on each problem, cold (no warm start; it needs none at these sizes)."""

    backend = Backend.DAQP

    def __init__(self, tolerances: Tolerances | None = None) -> None:
        super().__init__(tolerances)
        try:
            import daqp
        except ImportError:
            raise SolverError(
                "QP backend 'daqp' is not installed. Install it with 'pip install "
                "coop_qp[solvers]'."
            ) from None

        self._solve = daqp.solve
        self._settings = BACKEND_SETTINGS[Backend.DAQP]
        self._dims: tuple[int, int, int, bool] | None = None

    def _layout(self, p: QPProblem) -> None:
        """Preallocate the stacked rows for ``p``'s dimensions."""
        n, n_eq, n_in, box = p.n, p.n_eq, p.n_in, p.has_box
        k = n if box else 0
        self._k = k
        self._Ab = np.zeros((n_eq + n_in, n))
        self._bu = np.zeros(k + n_eq + n_in)
        self._bl = np.zeros(k + n_eq + n_in)
        self._sense = np.zeros(k + n_eq + n_in, dtype=np.int32)
        self._dims = (n, n_eq, n_in, box)

    def solve(self, problem: QPProblem) -> QPSolution:
        p = problem
        start = time.perf_counter()
        self.cut = self.deadline is not None and start >= self.deadline
        n, n_eq, n_in = p.n, p.n_eq, p.n_in
        if self.cut:
            z0 = np.zeros(n)
            return _checked(p, z0, np.zeros(n_eq), np.zeros(n_in), z0, False,
                            "time budget exhausted", 0, 0.0, self.tolerances)  # fmt: skip
        if self._dims != (n, n_eq, n_in, p.has_box):
            self._layout(p)
        k = self._k
        Ab, bu, bl, sense = self._Ab, self._bu, self._bl, self._sense
        Ab[:n_eq] = p.A
        Ab[n_eq:] = p.C
        if k:
            bu[:k], bl[:k] = p.ub, p.lb
        bu[k : k + n_eq] = p.b
        bl[k : k + n_eq] = p.b
        bu[k + n_eq :] = p.u
        bl[k + n_eq :] = p.l
        np.clip(bu, -DAQP_INF, DAQP_INF, out=bu)
        np.clip(bl, -DAQP_INF, DAQP_INF, out=bl)
        sense[:] = 0
        sense[k : k + n_eq] = EQUALITY
        limit = 0.0 if self.deadline is None else max(self.deadline - start, 1e-6)
        try:
            x, _, flag, info = self._solve(
                p.H, p.g, Ab, bu, bl, sense, time_limit=limit, **self._settings
            )
        except Exception as exc:  # noqa: BLE001 - any backend error is a failed solve
            z0 = np.zeros(n)
            return _checked(p, z0, np.zeros(n_eq), np.zeros(n_in), z0, False,
                            f"daqp raised {type(exc).__name__}: {exc}", 0,
                            time.perf_counter() - start, self.tolerances)  # fmt: skip
        flag = int(flag)
        self.cut = (
            self.deadline is not None
            and flag not in _SOLVED
            and time.perf_counter() >= self.deadline
        )
        lam = np.asarray(info["lam"], dtype=float)
        z_box = lam[:k].copy() if k else np.zeros(n)
        y = lam[k : k + n_eq].copy()
        z = lam[k + n_eq :].copy()
        return _checked(
            p,
            np.asarray(x, dtype=float),
            y,
            z,
            z_box,
            flag in _SOLVED,
            "solved" if flag in _SOLVED else f"daqp exit flag {flag}",
            int(info["iterations"]),
            time.perf_counter() - start,
            self.tolerances,
        )


def make_direct_solver(backend: Backend | str, tolerances: Tolerances | None = None) -> QPSolver:
    """:func:`coop_qp.qp.solver.make_solver`, with DAQP called directly (:class:`DaqpSolver`)
    instead of through qpsolvers."""
    if backend is Backend.DAQP or backend == Backend.DAQP.value:
        return DaqpSolver(tolerances)
    return make_solver(backend, tolerances)
