"""QP solvers: a persistent ProxQP dense solver (built once, updated every tick, warm
started) and any qpsolvers backend, behind one interface that checks every answer.

Tolerances, and why (see ``docs/qp.md``): ProxQP stops on ``eps_abs`` on the primal and
dual residuals; at its default (1e-5) it can stop with a multiplier on a constraint that
is not active at the optimum, and the torques are then off by far more than 1e-5. Every
problem the controllers build is written in units where 1 is a meaningful amount (torques
divided by their limits, internal wrenches by their bounds, accelerations in m/s^2 and
rad/s^2), so an absolute ``eps_abs = 1e-9`` with the duality-gap check on makes the
returned active set the right one (tested against quadprog and daqp on QPs recorded from
closed-loop runs). Independently of what a solver says, :func:`~coop_qp.qp.problem.kkt_residuals`
is evaluated on its answer and a solution is accepted only if the residuals pass
``Tolerances.check_primal`` / ``check_dual`` (for ProxQP, also an iterate returned at
``max_iter``: the KKT conditions, not the solver's status, define a solution).
"""

from __future__ import annotations

import time
import warnings
from abc import ABC, abstractmethod
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np

from coop_qp.exceptions import SolverError
from coop_qp.qp.problem import QPProblem, QPSolution, kkt_residuals

INFEASIBILITY_TOL = 1e-8  # ProxQP's eps_primal_inf / eps_dual_inf
MIN_BUDGET_ITERATIONS = 8  # iterations a started solve always gets (outer and inner caps)


class Backend(Enum):
    """Which QP solver runs: ProxQP directly (persistent, warm started), DAQP directly, or
    another one via qpsolvers. ``AUTO`` is not a solver: the QP controllers resolve it per
    stage (:func:`coop_qp.qp.daqp_solver.stage_backends`)."""

    PROXQP = "proxqp"
    DAQP = "daqp"
    QUADPROG = "quadprog"
    OSQP = "osqp"
    CLARABEL = "clarabel"
    PIQP = "piqp"
    AUTO = "auto"


SOLVERS: tuple[Backend, ...] = tuple(b for b in Backend if b is not Backend.AUTO)
"""The backends that are solvers (every :class:`Backend` but ``AUTO``)."""


@dataclass(frozen=True)
class Tolerances:
    """Stopping and acceptance tolerances (module docstring).

    Attributes:
        eps_abs: ProxQP absolute stopping tolerance on the primal, dual residuals and the
            duality gap (units of the scaled problem).
        max_iter: ProxQP iteration cap per solve.
        max_iter_in: ProxQP inner-iteration cap per outer iteration (ProxQP's default,
            1500, lets an infeasible QP run 600 000 iterations, seconds, before giving up).
        check_primal: largest accepted primal residual of any answer.
        check_dual: largest accepted dual residual and complementarity (a multiplier on a
            row that is not active, or of the wrong sign), relative to the size of the
            cost gradient and the multipliers (:class:`~coop_qp.qp.problem.Residuals`).
    """

    eps_abs: float = 1e-9
    max_iter: int = 300
    max_iter_in: int = 100
    check_primal: float = 1e-6
    check_dual: float = 1e-6

    def __post_init__(self) -> None:
        for name in ("eps_abs", "check_primal", "check_dual"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"Tolerances.{name} must be positive, got {value!r}.")
        if self.max_iter < 1:
            raise ValueError(f"Tolerances.max_iter must be at least 1, got {self.max_iter!r}.")


def _checked(
    problem: QPProblem,
    x: np.ndarray,
    y: np.ndarray,
    z: np.ndarray,
    z_box: np.ndarray,
    solved: bool,
    status: str,
    iterations: int,
    seconds: float,
    tol: Tolerances,
) -> QPSolution:
    res = kkt_residuals(problem, x, y, z, z_box)
    found = solved and res.ok(tol.check_primal, tol.check_dual)
    return QPSolution(
        x=x,
        y=y,
        z=z,
        z_box=z_box,
        found=found,
        status=status if found or not solved else f"{status} (rejected: {res})",
        iterations=iterations,
        solve_time_us=seconds * 1e6,
        residuals=res,
    )


class QPSolver(ABC):
    """Solves :class:`~coop_qp.qp.problem.QPProblem` instances; never raises on failure.

    Attributes:
        deadline: ``time.perf_counter()`` value by which the next solve should return, or
            None (no time budget). ProxQP and DAQP bound their iterations from their
            measured time per iteration (never below a minimum: a solve that starts past
            the deadline, the process having lost the processor, is still tried); a
            qpsolvers backend cannot be capped and runs to its end. The relaxing solver
            starts no stage after the deadline. :attr:`cut` says whether the last solve
            was cut short.
        iteration_cap: the iterations the next solve may run (None: the solver's own cap
            or the :attr:`deadline`'s); set by an iteration budget
            (:class:`~coop_qp.qp.relaxation.RelaxingSolver`), never below a started
            solve's minimum. Unlike the deadline, it does not depend on the machine's speed.
        seconds_per_iteration: the nominal cost of one iteration [s], measured once (on two
            Pandas, the 2-core AMD EPYC of docs/performance.md); it converts a time budget
            into an iteration budget.
    """

    backend: Backend
    seconds_per_iteration: float = 2e-5

    def __init__(self, tolerances: Tolerances | None = None) -> None:
        self.tolerances = tolerances or Tolerances()
        self.deadline: float | None = None
        self.iteration_cap: int | None = None
        self.cut = False  # the last solve was shortened or skipped by the deadline

    @abstractmethod
    def solve(self, problem: QPProblem) -> QPSolution:
        """The solution; ``found`` is False if the backend failed or the answer is wrong."""

    def work(self, solution: QPSolution) -> float:
        """The nominal solver work [s] of ``solution``, this solver's last answer: its
        iterations (at least one) at :attr:`seconds_per_iteration`."""
        return max(solution.iterations, 1) * self.seconds_per_iteration


class FallbackSolver(QPSolver):
    """``primary``'s answer, else (not found, not cut by the budget) ``secondary``'s.

    The relaxing solver's least-violation stages are nearly linear programs: DAQP (an
    active-set solver on a Hessian regularized by 1e-10) solves them in a few iterations
    almost always, and where it fails ProxQP (proximal, slower) takes over.
    """

    def __init__(self, primary: QPSolver, secondary: QPSolver) -> None:
        super().__init__(primary.tolerances)
        self.primary, self.secondary = primary, secondary
        self.backend = primary.backend
        self.seconds_per_iteration = primary.seconds_per_iteration
        self._work = 0.0

    def solve(self, problem: QPProblem) -> QPSolution:
        first = self.primary
        first.deadline, first.iteration_cap = self.deadline, self.iteration_cap
        sol = first.solve(problem)
        self._work = first.work(sol)
        self.cut = first.cut
        if sol.found or self.cut:
            return sol
        second = self.secondary
        second.deadline = self.deadline
        if self.iteration_cap is not None:
            left = self.iteration_cap * first.seconds_per_iteration - self._work
            second.iteration_cap = max(int(left / second.seconds_per_iteration), 0)
        retry = second.solve(problem)
        self._work += second.work(retry)
        self.cut = second.cut
        return retry

    def work(self, solution: QPSolution) -> float:
        return self._work


class ProxQPSolver(QPSolver):
    """A persistent ``proxsuite.proxqp.dense.QP``: built on the first problem, updated
    (matrices and vectors) and warm started from its previous result on every later one.

    It is rebuilt only when the problem's dimensions change. After a failed solve the next
    one starts cold, and a failed warm-started solve is retried once from a cold start.

    Args:
        tolerances: stopping and acceptance tolerances.
        update_preconditioner: recompute ProxQP's Ruiz equilibration every tick (slower;
            the problem's scales barely change between ticks, so off by default).

    Attributes:
        check_duality_gap: also stop on the duality gap (default; at the same ``eps_abs``
            it makes the torques 40x more accurate on the recorded QPs).
    """

    backend = Backend.PROXQP

    def __init__(
        self, tolerances: Tolerances | None = None, update_preconditioner: bool = False
    ) -> None:
        super().__init__(tolerances)
        self.update_preconditioner = update_preconditioner
        self.check_duality_gap = True
        self._qp: Any = None
        self._dims: tuple[int, int, int, bool] | None = None
        self._warm = False
        self.builds = 0
        self._sec_per_iter = 2e-5  # running estimate [s] (budgeted iteration caps)

    def _iteration_caps(self) -> tuple[int, int]:
        """(outer, inner) iteration caps for the time left before :attr:`deadline`
        (ProxQP's own ``max_iter`` and ``max_iter_in`` without one).

        With ``k`` iterations fitting in the time left (measured time per iteration), the
        outer cap is ``k`` (at least :data:`MIN_BUDGET_ITERATIONS`) and the inner one
        ``k / 8`` (at least 1): a warm-started tick (2-6 iterations, 1-2 per outer one) is
        not changed by the budget, and a stage that cannot converge stops after about the
        budget (the relaxation stages run about one inner iteration per outer one).

        Not a bound on the wall time: ProxQP cannot be interrupted, and a near-infeasible
        hard QP runs tens of inner iterations per outer one (a hostile task at a 1 ms
        budget: 7 ms median, 16 ms at most over 300 ticks). Caps on the product (outer x
        inner within ``k``) fix that but starve ``qp_minimax``'s relaxed ticks, and learning
        the ratio per solver cut some of them too (measured, docs/performance.md); the
        default ``solver = "auto"`` solves the ``qp`` controller's hard QP with DAQP, whose
        cap does bound it."""
        tol = self.tolerances
        if self.iteration_cap is not None:
            fits = self.iteration_cap
        elif self.deadline is None:
            return tol.max_iter, tol.max_iter_in
        else:
            fits = max(0, int((self.deadline - time.perf_counter()) / self._sec_per_iter))
        least = MIN_BUDGET_ITERATIONS
        return min(tol.max_iter, max(fits, least)), min(tol.max_iter_in, max(fits // 8, 1))

    def _budgeted_run(self) -> tuple[bool, str, int]:
        """One solve within the deadline: (candidate, status, iterations)."""
        outer, inner = self._iteration_caps()
        s = self._qp.settings
        s.max_iter, s.max_iter_in = outer, inner
        start = time.perf_counter()
        solved, status = self._run()
        info = self._qp.results.info
        iterations = int(info.iter)
        tol = self.tolerances
        if (outer < tol.max_iter and status == "PROXQP_MAX_ITER_REACHED") or (
            inner < tol.max_iter_in and iterations >= inner * max(int(info.iter_ext), 1) > 1
        ):
            self.cut = True  # a lowered cap was reached
        if iterations > 0:  # one preempted solve may at most double the estimate
            per = min((time.perf_counter() - start) / iterations, 2.0 * self._sec_per_iter)
            self._sec_per_iter = max(0.5 * self._sec_per_iter + 0.5 * per, 1e-7)
        return solved, status, iterations

    def _settings(self, qp: Any) -> None:
        from proxsuite import proxqp

        s = qp.settings
        s.eps_abs = self.tolerances.eps_abs
        s.eps_rel = 0.0
        s.max_iter = self.tolerances.max_iter
        s.max_iter_in = self.tolerances.max_iter_in
        # ProxQP's default 1e-4 declares feasible minimax QPs (a linear cost of 100 on t)
        # primal infeasible after 5 iterations; 1e-8 lets them solve (23 iterations).
        s.eps_primal_inf = INFEASIBILITY_TOL
        s.eps_dual_inf = INFEASIBILITY_TOL
        s.check_duality_gap = self.check_duality_gap
        s.eps_duality_gap_abs = self.tolerances.eps_abs
        s.eps_duality_gap_rel = 0.0
        s.verbose = False
        s.compute_timings = False
        s.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT

    def _args(self, p: QPProblem) -> list[np.ndarray | None]:
        args: list[np.ndarray | None] = [
            p.H,
            p.g,
            p.A if p.n_eq else None,
            p.b if p.n_eq else None,
            p.C if p.n_in else None,
            p.l if p.n_in else None,
            p.u if p.n_in else None,
        ]
        if p.has_box:
            args += [p.lb, p.ub]
        return args

    def _load(self, p: QPProblem, cold: bool) -> None:
        """Build or update the solver with ``p``. The initial-guess mode must be set before
        ``update``: switching it from cold to warm after an update leaves ProxQP 0.8 in a
        state where the next solve runs to ``max_iter`` (1.5 million inner iterations)."""
        start = time.perf_counter()
        from proxsuite import proxqp

        guess = proxqp.InitialGuess
        mode = (
            guess.EQUALITY_CONSTRAINED_INITIAL_GUESS
            if cold
            else guess.WARM_START_WITH_PREVIOUS_RESULT
        )
        dims = (p.n, p.n_eq, p.n_in, p.has_box)
        if self._qp is None or dims != self._dims:
            self._qp = proxqp.dense.QP(p.n, p.n_eq, p.n_in, box_constraints=p.has_box)
            self._settings(self._qp)
            self._qp.settings.initial_guess = mode
            self._qp.init(*self._args(p))
            self._dims = dims
            self._warm = False
            self.builds += 1
            if self.deadline is not None:  # a (re)build is setup, once: not the tick's budget
                self.deadline += time.perf_counter() - start
        else:
            self._qp.settings.initial_guess = mode
            self._qp.update(*self._args(p), update_preconditioner=self.update_preconditioner)

    def _run(self) -> tuple[bool, str]:
        """Solve; a candidate is any iterate ProxQP did not prove infeasible. Whether it is
        accepted is decided by the KKT check: at ``max_iter`` on a nearly linear program
        (the relaxation stages) ProxQP's duality-gap test can lag far behind residuals
        that are already at 1e-10."""
        from proxsuite import proxqp

        self._qp.solve()
        status = self._qp.results.info.status
        out = proxqp.QPSolverOutput
        candidate = status in (out.PROXQP_SOLVED, out.PROXQP_MAX_ITER_REACHED)
        return candidate, str(status).split(".")[-1]

    def solve(self, problem: QPProblem) -> QPSolution:
        p = problem
        start = time.perf_counter()
        self.cut = False
        try:
            warm = self._warm and self._qp is not None
            self._load(p, cold=not warm)
            solved, status, iterations = self._budgeted_run()
            sol = self._solution(p, solved, status, iterations, time.perf_counter() - start)
            if not sol.found and warm and not self.cut:
                self._load(p, cold=True)
                solved, status, more = self._budgeted_run()
                iterations += more
                sol = self._solution(p, solved, status, iterations, time.perf_counter() - start)
        except (RuntimeError, ValueError, TypeError) as exc:
            self._qp = None  # rebuild next time
            self._warm = False
            n = p.n
            return _checked(
                p,
                np.zeros(n),
                np.zeros(p.n_eq),
                np.zeros(p.n_in),
                np.zeros(n),
                False,
                f"ProxQP raised {type(exc).__name__}: {exc}",
                0,
                time.perf_counter() - start,
                self.tolerances,
            )
        self._warm = sol.found
        return sol

    def _solution(
        self, p: QPProblem, solved: bool, status: str, iterations: int, seconds: float
    ) -> QPSolution:
        r = self._qp.results
        z_all = np.array(r.z)
        z, z_box = (z_all[: p.n_in], z_all[p.n_in :]) if p.has_box else (z_all, np.zeros(p.n))
        return _checked(
            p,
            np.array(r.x),
            np.array(r.y),
            z,
            z_box,
            solved,
            status,
            iterations,
            seconds,
            self.tolerances,
        )


# Settings each qpsolvers backend gets: tight enough to be a reference, where it has any.
BACKEND_SETTINGS: dict[Backend, dict[str, Any]] = {
    Backend.DAQP: {"primal_tol": 1e-10, "dual_tol": 1e-10},
    Backend.QUADPROG: {},
    Backend.OSQP: {
        "eps_abs": 1e-8,
        "eps_rel": 0.0,
        "max_iter": 40000,
        "polishing": True,
        "verbose": False,
        "raise_error": False,
    },
    Backend.CLARABEL: {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10},
    Backend.PIQP: {"eps_abs": 1e-10, "eps_rel": 0.0},
}


SPARSE_BACKENDS = frozenset({Backend.OSQP, Backend.CLARABEL})  # they take CSC matrices


def _iterations(extras: Any) -> int:
    """Iteration count from a qpsolvers ``Solution.extras`` where the backend reports one."""
    if not isinstance(extras, dict):
        return 0
    if "iterations" in extras:  # quadprog: [iterations, ...]
        return int(np.ravel(extras["iterations"])[0])
    info = extras.get("info")
    return int(getattr(info, "iter", 0) or 0)


@dataclass(frozen=True)
class _OneSided:
    """``G x <= h`` rows made from a problem's inequalities and finite bounds, and where
    each row came from (for mapping the multipliers back)."""

    G: np.ndarray
    h: np.ndarray
    upper_rows: np.ndarray  # index into C rows of each "C x <= u" row
    lower_rows: np.ndarray
    upper_box: np.ndarray
    lower_box: np.ndarray


def one_sided(p: QPProblem) -> _OneSided:
    """Inequalities and bounds of ``p`` as ``G x <= h`` (finite sides only)."""
    up = np.flatnonzero(np.isfinite(p.u))
    lo = np.flatnonzero(np.isfinite(p.l))
    ub = np.flatnonzero(np.isfinite(p.ub))
    lb = np.flatnonzero(np.isfinite(p.lb))
    eye = np.eye(p.n)
    G = np.vstack([p.C[up], -p.C[lo], eye[ub], -eye[lb]])
    h = np.concatenate([p.u[up], -p.l[lo], p.ub[ub], -p.lb[lb]])
    return _OneSided(G, h, up, lo, ub, lb)


class QpsolversSolver(QPSolver):
    """One qpsolvers backend, called afresh on every problem (no warm start).

    Args:
        backend: any backend but :attr:`Backend.PROXQP`.
        tolerances: acceptance tolerances (the backend's own are in :data:`BACKEND_SETTINGS`).
    """

    def __init__(self, backend: Backend, tolerances: Tolerances | None = None) -> None:
        super().__init__(tolerances)
        if backend is Backend.PROXQP:
            raise ValueError("use ProxQPSolver for ProxQP (persistent, warm started).")
        import qpsolvers

        if backend.value not in qpsolvers.available_solvers:
            raise SolverError(
                f"QP backend {backend.value!r} is not installed; available: "
                f"{', '.join(sorted(qpsolvers.available_solvers))}. Install it with "
                f"'pip install coop_qp[solvers]'."
            )
        self.backend = backend

    def solve(self, problem: QPProblem) -> QPSolution:
        import qpsolvers

        p = problem
        start = time.perf_counter()
        self.cut = False  # runs to its own end: a qpsolvers backend cannot be capped
        rows = one_sided(p)
        P, G, A = p.H, rows.G, p.A
        if self.backend in SPARSE_BACKENDS:
            from scipy import sparse

            P, G, A = sparse.csc_matrix(P), sparse.csc_matrix(G), sparse.csc_matrix(A)
        qp = qpsolvers.Problem(
            P=P,
            q=p.g,
            G=G if rows.G.shape[0] else None,
            h=rows.h if rows.G.shape[0] else None,
            A=A if p.n_eq else None,
            b=p.b if p.n_eq else None,
        )
        try:
            with warnings.catch_warnings():  # e.g. "AlmostSolved": the KKT check judges
                warnings.simplefilter("ignore")
                sol = qpsolvers.solve_problem(
                    qp, solver=self.backend.value, **BACKEND_SETTINGS[self.backend]
                )
            solved = bool(sol.found) and sol.x is not None
        except Exception as exc:  # noqa: BLE001 - any backend error is a failed solve
            sol, solved = None, False
            status = f"{self.backend.value} raised {type(exc).__name__}: {exc}"
        seconds = time.perf_counter() - start
        x = np.zeros(p.n)
        y = np.zeros(p.n_eq)
        z = np.zeros(p.n_in)
        z_box = np.zeros(p.n)
        if solved and sol is not None:
            status = "solved"
            x = np.asarray(sol.x, dtype=float)
            if p.n_eq and sol.y is not None:
                y = np.asarray(sol.y, dtype=float)
            if rows.G.shape[0] and sol.z is not None:
                zg = np.asarray(sol.z, dtype=float)
                k = 0
                for idx, sign, target in (
                    (rows.upper_rows, 1.0, z),
                    (rows.lower_rows, -1.0, z),
                    (rows.upper_box, 1.0, z_box),
                    (rows.lower_box, -1.0, z_box),
                ):
                    np.add.at(target, idx, sign * zg[k : k + idx.size])
                    k += idx.size
        elif sol is not None:
            status = "not solved"
        iterations = _iterations(sol.extras) if sol is not None else 0
        return _checked(p, x, y, z, z_box, solved, status, iterations, seconds, self.tolerances)


def make_solver(backend: Backend | str, tolerances: Tolerances | None = None) -> QPSolver:
    """A solver for ``backend`` (a :class:`Backend` or its name)."""
    if isinstance(backend, str):
        try:
            backend = Backend(backend)
        except ValueError:
            raise SolverError(
                f"unknown QP backend {backend!r}; known: {', '.join(b.value for b in Backend)}."
            ) from None
    if backend is Backend.AUTO:
        raise SolverError(
            "QP backend 'auto' picks a solver per stage and only the qp and qp_minimax "
            "controllers offer it; name one of: " + ", ".join(b.value for b in SOLVERS) + "."
        )
    if backend is Backend.PROXQP:
        return ProxQPSolver(tolerances)
    return QpsolversSolver(backend, tolerances)
