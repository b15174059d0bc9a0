"""Accumulates cost terms and constraint blocks into one :class:`~coop_qp.qp.problem.QPProblem`.

Tasks (:mod:`coop_qp.qp.cooperative.costs`) add weighted least-squares terms ``w |M x - m|^2``;
constraints (:mod:`coop_qp.qp.cooperative.constraints`) add named row blocks. The builder owns the
index arithmetic, so the tasks and constraints read like their equations.
"""

from __future__ import annotations

import numpy as np

from coop_qp.qp.problem import INF, Block, Priority, QPProblem


class ProblemBuilder:
    """A QP under construction over ``n`` variables (named by ``variables``)."""

    def __init__(self, n: int, variables: tuple[Block, ...] = ()) -> None:
        self.n = n
        self.variables = variables
        self.H = np.zeros((n, n))
        self.g = np.zeros(n)
        self.lb = np.full(n, -INF)
        self.ub = np.full(n, INF)
        self._eq: list[tuple[str, np.ndarray, np.ndarray, Priority]] = []
        self._in: list[tuple[str, np.ndarray, np.ndarray, np.ndarray, Priority]] = []

    # -- cost -----------------------------------------------------------------------------

    def add_least_squares(
        self, columns: slice, M: np.ndarray, m: np.ndarray, weight: np.ndarray | float
    ) -> None:
        """Add ``sum_k w_k ((M x_c)_k - m_k)^2`` with ``x_c = x[columns]``.

        ``weight`` is a scalar or one weight per row of ``M``.
        """
        WM = (np.asarray(weight, dtype=float) * M.T).T if np.ndim(weight) else weight * M
        self.H[columns, columns] += 2.0 * M.T @ WM
        self.g[columns] -= 2.0 * WM.T @ m

    def add_least_squares_full(
        self, M: np.ndarray, m: np.ndarray, weight: np.ndarray | float
    ) -> None:
        """Add ``sum_k w_k ((M x)_k - m_k)^2`` with ``M`` over all variables."""
        WM = (np.asarray(weight, dtype=float) * M.T).T if np.ndim(weight) else weight * M
        self.H += 2.0 * M.T @ WM
        self.g -= 2.0 * WM.T @ m

    def add_diagonal(self, columns: slice, weight: np.ndarray | float) -> None:
        """Add ``sum w x_k^2`` over ``x[columns]`` (regularization)."""
        d = np.einsum("ii->i", self.H)  # a writable view of the diagonal
        d[columns] += 2.0 * np.asarray(weight, dtype=float)

    def add_linear(self, columns: slice, c: np.ndarray | float) -> None:
        """Add ``c^T x[columns]``."""
        self.g[columns] += c

    # -- constraints ------------------------------------------------------------------------

    def add_equality(
        self, name: str, A: np.ndarray, b: np.ndarray, priority: Priority = Priority.HARD
    ) -> None:
        """``A x = b`` with ``A`` over all variables."""
        self._eq.append((name, A, b, priority))

    def add_inequality(
        self,
        name: str,
        C: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        priority: Priority = Priority.HARD,
    ) -> None:
        """``lower <= C x <= upper`` with ``C`` over all variables (+-inf allowed)."""
        self._in.append((name, C, lower, upper, priority))

    def set_bounds(
        self, columns: slice, lower: np.ndarray | float, upper: np.ndarray | float
    ) -> None:
        """``lower <= x[columns] <= upper`` (hard box; never relaxed)."""
        self.lb[columns] = lower
        self.ub[columns] = upper

    def build(self) -> QPProblem:
        H = 0.5 * (self.H + self.H.T)
        eq_blocks, in_blocks = [], []
        k = 0
        for name, A, _, prio in self._eq:
            eq_blocks.append(Block(name, k, k + A.shape[0], prio))
            k += A.shape[0]
        k = 0
        for name, C, _, _, prio in self._in:
            in_blocks.append(Block(name, k, k + C.shape[0], prio))
            k += C.shape[0]
        n = self.n
        A = np.vstack([e[1] for e in self._eq]) if self._eq else np.zeros((0, n))
        b = np.concatenate([e[2] for e in self._eq]) if self._eq else np.zeros(0)
        C = np.vstack([e[1] for e in self._in]) if self._in else np.zeros((0, n))
        lo = np.concatenate([e[2] for e in self._in]) if self._in else np.zeros(0)
        hi = np.concatenate([e[3] for e in self._in]) if self._in else np.zeros(0)
        return QPProblem(
            H=H,
            g=self.g.copy(),
            A=A,
            b=b,
            C=C,
            l=lo,
            u=hi,
            lb=self.lb.copy(),
            ub=self.ub.copy(),
            eq_blocks=tuple(eq_blocks),
            in_blocks=tuple(in_blocks),
            variables=self.variables,
        )
