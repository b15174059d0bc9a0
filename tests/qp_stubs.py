"""Test doubles for the QP solvers."""

from __future__ import annotations

import numpy as np

from coop_qp.qp.problem import QPProblem, QPSolution, Residuals
from coop_qp.qp.solver import Backend, QPSolver


class BrokenSolver(QPSolver):
    """A backend that never solves."""

    backend = Backend.PROXQP

    def solve(self, problem: QPProblem) -> QPSolution:
        z = np.zeros(problem.n)
        res = Residuals(np.inf, np.inf, np.inf)
        return QPSolution(
            z, np.zeros(problem.n_eq), np.zeros(problem.n_in), z, False, "broken", 0, 1.0, res
        )
