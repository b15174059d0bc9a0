"""DAQP called directly against ProxQP and against DAQP through qpsolvers, its multipliers
through the KKT check, box bounds, infeasibility and the time budget."""

from __future__ import annotations

import time

import numpy as np
import pytest
from test_qp_solver import SETS, _infeasible_qp, load_set

from coop_qp.qp.daqp_solver import MIN_ITERATIONS, DaqpSolver, make_direct_solver
from coop_qp.qp.problem import QPProblem
from coop_qp.qp.solver import Backend, ProxQPSolver, QpsolversSolver, make_solver


@pytest.mark.parametrize("name", SETS)
def test_direct_daqp_agrees_with_proxqp_and_qpsolvers(name: str) -> None:
    """On every recorded QP the direct call is accepted by the KKT check and gives
    qpsolvers' DAQP answer to 1e-9 and ProxQP's torques to 1e-6 relative."""
    recorded = load_set(name)
    direct, via, prox = DaqpSolver(), make_solver(Backend.DAQP), ProxQPSolver()
    worst = 0.0
    for k, p in enumerate(recorded.problems):
        s = direct.solve(p)
        assert s.found, s.status
        r = via.solve(p)
        assert np.max(np.abs(s.x - r.x)) <= 1e-9 * max(1.0, float(np.max(np.abs(r.x))))
        tau, tau_ref = recorded.torques(k, s.x), recorded.torques(k, prox.solve(p).x)
        worst = max(worst, float(np.max(np.abs(tau - tau_ref)) / np.max(np.abs(tau_ref))))
    assert worst < 1e-6


def _qp_with_box() -> QPProblem:
    return QPProblem(
        H=np.eye(2), g=np.array([1.0, 1.0]), A=np.zeros((0, 2)), b=np.zeros(0),
        C=np.array([[1.0, 1.0]]), l=np.array([-10.0]), u=np.array([10.0]),
        lb=np.array([0.2, -np.inf]), ub=np.array([np.inf, -0.5]),
    )  # fmt: skip


def test_direct_daqp_box_and_infeasible() -> None:
    """Box bounds are honoured (their multipliers pass the KKT check); an infeasible QP is
    reported, not raised."""
    p = _qp_with_box()
    s = DaqpSolver().solve(p)
    assert s.found, s.status
    np.testing.assert_allclose(s.x, [0.2, -1.0], atol=1e-12)
    np.testing.assert_allclose(s.z_box, [-1.2, 0.0], atol=1e-12)
    bad = DaqpSolver().solve(_infeasible_qp())
    assert not bad.found and bad.status


def test_direct_daqp_past_deadline_still_solves_within_its_minimum() -> None:
    """A solve that starts past the deadline (the process lost the processor) still gets
    MIN_ITERATIONS: a tick's QP (a few iterations) is solved, a longer one is cut."""
    solver = DaqpSolver()
    solver.deadline = time.perf_counter() - 1.0
    ok = solver.solve(_qp_with_box())
    assert ok.found and not solver.cut, ok.status
    solver.deadline = time.perf_counter() - 1.0
    long = solver.solve(_many_active_qp())
    assert solver.cut and not long.found and long.iterations == MIN_ITERATIONS


def _many_active_qp() -> QPProblem:
    """30 variables, 80 two-sided rows: DAQP needs ~100 iterations."""
    rng = np.random.default_rng(0)
    n, m = 30, 80
    return QPProblem(
        H=np.eye(n), g=10.0 * rng.normal(size=n), A=np.zeros((0, n)), b=np.zeros(0),
        C=rng.normal(size=(m, n)), l=np.full(m, -0.1), u=np.full(m, 0.1),
        lb=np.full(n, -np.inf), ub=np.full(n, np.inf),
    )  # fmt: skip


def test_direct_daqp_budget_caps_iterations_not_wall_time() -> None:
    """The budget caps DAQP's iterations (what fits in the time left at the measured time
    per iteration), so a solve is cut by its own work, not by being preempted."""
    p = _many_active_qp()
    free = DaqpSolver().solve(p)
    assert free.found and free.iterations > 50, free.status
    solver = DaqpSolver()
    solver._sec_per_iter = 1e-4  # as measured on a slow machine: 10 iterations fit in 1 ms
    solver.deadline = time.perf_counter() + 1e-3
    s = solver.solve(p)
    assert solver.cut and not s.found and s.iterations == MIN_ITERATIONS, s.status
    roomy = DaqpSolver()
    roomy.deadline = time.perf_counter() + 1e-3  # ~1000 iterations fit at ~1 us each
    r = roomy.solve(p)
    assert r.found and not roomy.cut
    np.testing.assert_allclose(r.x, free.x, atol=1e-12)


def test_make_direct_solver() -> None:
    """DAQP is the direct solver; every other backend is make_solver's."""
    assert isinstance(make_direct_solver("daqp"), DaqpSolver)
    assert isinstance(make_direct_solver(Backend.DAQP), DaqpSolver)
    assert isinstance(make_direct_solver(Backend.PROXQP), ProxQPSolver)
    assert isinstance(make_direct_solver("quadprog"), QpsolversSolver)
