"""The QP solvers against each other on QPs rebuilt from states of real closed-loop runs,
and their handling of failures.

``tests/data/qp_states.npz`` holds joint states recorded from MuJoCo runs of the QP
controllers (regenerate with ``python tests/data/make_qp_states.py``): the heavy task at
10 kg (torque limits and internal-wrench bounds active), its minimax variant, the three-arm
task and the UR5 task with explicit torques. ``test_qp_closed_loop.py`` repeats the
comparison on QPs recorded live.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from coop_qp.controllers.qp import QPController
from coop_qp.models.team import TeamState
from coop_qp.qp.cooperative.formulation import build_problem, decode
from coop_qp.qp.cooperative.model import TickModel
from coop_qp.qp.problem import Block, QPProblem, kkt_residuals
from coop_qp.qp.solver import (
    SOLVERS,
    Backend,
    ProxQPSolver,
    QpsolversSolver,
    Tolerances,
    make_solver,
)
from coop_qp.scenario.assembly import assemble

DATA = Path(__file__).parents[1] / "data"
SETS = ("heavy10", "heavy_minimax", "three_arm", "ur5_explicit")


def _generator():  # noqa: ANN202 - the regeneration script, imported by path
    spec = importlib.util.spec_from_file_location("make_qp_states", DATA / "make_qp_states.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _split(v: np.ndarray, dofs: list[int]) -> tuple[np.ndarray, ...]:
    return tuple(np.split(v, np.cumsum(dofs)[:-1]))


@dataclass
class Recorded:
    controller: QPController
    ticks: list[TickModel]
    problems: list[QPProblem]

    def torques(self, k: int, x: np.ndarray) -> np.ndarray:
        return np.concatenate(decode(self.controller.layout, self.ticks[k], x).torques)


def load_set(name: str) -> Recorded:
    """Rebuild the QPs of one recorded set with the current code."""
    with np.load(DATA / "qp_states.npz") as data:
        task, controller, torques, mass = (str(v) for v in data[f"{name}/meta"])
        t, q, qd, q0 = (data[f"{name}/{k}"] for k in ("t", "q", "qd", "q0"))
    asm = assemble(_generator().scenario(task, controller, torques, float(mass)))
    ctrl = asm.controller
    assert isinstance(ctrl, QPController)
    dofs = ctrl.team.dofs
    ctrl.reset(TeamState(_split(q0, dofs), _split(np.zeros_like(q0), dofs)))
    ticks = [
        ctrl.tick(float(tk), TeamState(_split(qk, dofs), _split(qdk, dofs)))
        for tk, qk, qdk in zip(t, q, qd, strict=True)
    ]
    problems = [build_problem(ctrl.layout, tk, ctrl.settings) for tk in ticks]
    return Recorded(ctrl, ticks, problems)


@pytest.fixture(scope="module", params=SETS)
def recorded(request: pytest.FixtureRequest) -> Recorded:
    return load_set(request.param)


def test_recorded_sets_are_near_the_limits() -> None:
    """The recorded QPs have active torque limits, peak-ratio and internal-wrench rows."""
    active: dict[str, int] = {}
    for name in ("heavy10", "heavy_minimax"):
        rec = load_set(name)
        ref = make_solver(Backend.QUADPROG)
        for p in rec.problems:
            s = ref.solve(p)
            for b in p.in_blocks:
                if np.any(np.abs(s.z[b.rows]) > 1e-9):
                    active[b.name] = active.get(b.name, 0) + 1
    assert active.get("torque_limits", 0) >= 50
    assert active.get("peak_lower", 0) >= 100
    assert active.get("internal_wrench", 0) >= 300


def test_proxqp_agrees_with_quadprog_and_daqp(recorded: Recorded) -> None:
    """ProxQP (persistent, warm started, our tolerances) gives the torques of quadprog and
    daqp to 1e-6 relative on every recorded QP, with small KKT residuals."""
    prox = ProxQPSolver()
    refs = [make_solver(Backend.QUADPROG), make_solver(Backend.DAQP)]
    worst = 0.0
    for k, p in enumerate(recorded.problems):
        s = prox.solve(p)
        assert s.found, s.status
        assert s.residuals.primal < 1e-8 and s.residuals.dual < 1e-7
        assert s.residuals.complementarity < 1e-7
        tau = recorded.torques(k, s.x)
        for ref in refs:
            r = ref.solve(p)
            assert r.found, r.status
            tau_ref = recorded.torques(k, r.x)
            worst = max(worst, float(np.max(np.abs(tau - tau_ref)) / np.max(np.abs(tau_ref))))
    assert worst < 1e-6
    assert prox.builds == 1  # built once, updated on every later QP


def test_other_backends_agree(recorded: Recorded) -> None:
    """OSQP (polished), Clarabel and PIQP give the same torques to 1e-5 on a subset."""
    ref = make_solver(Backend.QUADPROG)
    for backend in (Backend.OSQP, Backend.CLARABEL, Backend.PIQP):
        solver = make_solver(backend)
        for k in range(0, len(recorded.problems), 25):
            p = recorded.problems[k]
            s, r = solver.solve(p), ref.solve(p)
            assert s.found, f"{backend.value}: {s.status}"
            tau, tau_ref = recorded.torques(k, s.x), recorded.torques(k, r.x)
            assert np.max(np.abs(tau - tau_ref)) < 1e-5 * np.max(np.abs(tau_ref)), backend


def _box_qp() -> QPProblem:
    """min |x - (2, -3)|^2 s.t. x0 + x1 = 1, -1 <= x0 - x1 <= 1, x1 >= -0.5 (box)."""
    inf = np.inf
    return QPProblem(
        H=2 * np.eye(2),
        g=np.array([-4.0, 6.0]),
        A=np.array([[1.0, 1.0]]),
        b=np.array([1.0]),
        C=np.array([[1.0, -1.0]]),
        l=np.array([-1.0]),
        u=np.array([1.0]),
        lb=np.array([-inf, -0.5]),
        ub=np.array([inf, inf]),
        eq_blocks=(Block("sum", 0, 1),),
        in_blocks=(Block("diff", 0, 1),),
    )


@pytest.mark.parametrize("backend", SOLVERS)
def test_every_backend_solves_a_known_qp(backend: Backend) -> None:
    """Every backend finds x = (1, 0) with multipliers that pass the KKT check."""
    s = make_solver(backend).solve(_box_qp())
    assert s.found, s.status
    np.testing.assert_allclose(s.x, [1.0, 0.0], atol=1e-7)
    # Stationarity: (-2, 6) + y (1, 1) + z (1, -1) = 0 -> y = -2, z = 4 (upper side active).
    np.testing.assert_allclose([s.y[0], s.z[0]], [-2.0, 4.0], atol=1e-6)
    assert s.residuals.ok(1e-8, 1e-6)


def test_kkt_residuals_detect_a_wrong_active_set() -> None:
    """A point that satisfies the constraints but with a multiplier on an inactive row, or
    the right point with the wrong sign, fails the check."""
    p = _box_qp()
    x, y = np.array([1.0, 0.0]), np.array([-2.0])
    good = kkt_residuals(p, x, y, np.array([4.0]), np.zeros(2))
    assert good.ok(1e-12, 1e-12)
    # The box x1 >= -0.5 declared active (with the multiplier that keeps stationarity)
    # although x1 = 0: complementarity 0.5 * 1.
    wrong = kkt_residuals(p, x, np.array([-1.5]), np.array([3.5]), np.array([0.0, -1.0]))
    assert wrong.dual == pytest.approx(0.0, abs=1e-12)
    assert wrong.complementarity == pytest.approx(0.5) and not wrong.ok(1e-6, 1e-6)
    # A multiplier on x0's upper side, which has no bound.
    sign = kkt_residuals(p, x, np.array([-2.0]), np.array([2.0]), np.array([2.0, 0.0]))
    assert sign.complementarity == pytest.approx(2.0)
    nan = kkt_residuals(p, np.array([np.nan, 0.0]), np.zeros(1), np.zeros(1), np.zeros(2))
    assert not nan.ok(1.0, 1.0)


def _infeasible_qp() -> QPProblem:
    p = _box_qp()
    return QPProblem(
        H=p.H, g=p.g, A=p.A, b=p.b, C=p.C, l=np.array([5.0]), u=np.array([6.0]),
        lb=np.array([-np.inf, -0.5]), ub=np.array([np.inf, 0.0]),
        eq_blocks=p.eq_blocks, in_blocks=p.in_blocks,
    )  # fmt: skip


@pytest.mark.parametrize("backend", SOLVERS)
def test_infeasible_qp_is_reported_not_raised(backend: Backend) -> None:
    """An infeasible QP returns found = False (no exception), with a status to read."""
    s = make_solver(backend).solve(_infeasible_qp())
    assert not s.found
    assert s.status


def test_proxqp_recovers_after_a_failure() -> None:
    """After an infeasible QP the persistent solver starts the next one cold and solves it."""
    solver = ProxQPSolver(Tolerances(max_iter=200))
    assert solver.solve(_box_qp()).found
    assert not solver.solve(_infeasible_qp()).found
    s = solver.solve(_box_qp())
    assert s.found
    np.testing.assert_allclose(s.x, [1.0, 0.0], atol=1e-7)


def test_unknown_and_missing_backends_are_named() -> None:
    """Errors name the bad backend and the known ones."""
    from coop_qp.exceptions import SolverError

    with pytest.raises(SolverError, match="unknown QP backend 'gurobi'; known: proxqp, daqp"):
        make_solver("gurobi")
    with pytest.raises(ValueError, match="use ProxQPSolver for ProxQP"):
        QpsolversSolver(Backend.PROXQP)


def test_problem_shapes_are_checked() -> None:
    """A malformed QPProblem names the array and the expected shape."""
    p = _box_qp()
    with pytest.raises(ValueError, match=r"QPProblem.C has shape \(1, 3\), expected \(1, 2\)"):
        QPProblem(
            H=p.H, g=p.g, A=p.A, b=p.b, C=np.ones((1, 3)), l=p.l, u=p.u, lb=p.lb, ub=p.ub
        )  # fmt: skip
    with pytest.raises(ValueError, match="in_blocks must cover rows 0..1"):
        QPProblem(
            H=p.H, g=p.g, A=p.A, b=p.b, C=p.C, l=p.l, u=p.u, lb=p.lb, ub=p.ub,
            in_blocks=(Block("x", 0, 2),),
        )  # fmt: skip


def test_auto_is_not_a_solver() -> None:
    """'auto' is resolved per stage by the QP controllers; asked of make_solver it is a
    clear error naming the real backends."""
    from coop_qp.exceptions import SolverError

    with pytest.raises(SolverError, match="only the qp and qp_minimax controllers.*proxqp, daqp"):
        make_solver("auto")
