"""Infeasible QPs near the limits: constraints give way in the documented priority order,
torque limits never do, and the controller keeps commanding feasible torques."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from qp_stubs import BrokenSolver

from coop_qp.controllers.qp import MinimaxQPController, QPController, QPParams
from coop_qp.models.team import TeamState
from coop_qp.models.trajectory import Reference
from coop_qp.qp.cooperative.costs import null_projector
from coop_qp.qp.cooperative.formulation import build_problem, decode
from coop_qp.qp.daqp_solver import make_direct_solver
from coop_qp.qp.problem import Priority
from coop_qp.qp.relaxation import RELAXATION_ORDER, RelaxingSolver, relaxable_rows
from coop_qp.qp.solver import Backend, make_solver
from coop_qp.reports import qp_report
from coop_qp.scenario.assembly import Assembly


def _controller(task: Assembly, cls: type[QPController] = QPController, **params: object):
    # These tests are about the relaxation, not the time budget (tests/kernels/test_fast_qp.py).
    params.setdefault("time_budget", 10.0)
    ctrl = cls(task.team, task.trajectory, dataclasses.replace(QPParams(), **params))
    ctrl.reset(TeamState(tuple(task.q0), tuple(np.zeros(a.nv) for a in task.arms)))
    return ctrl


def _rest(task: Assembly) -> TeamState:
    return TeamState(tuple(task.q0), tuple(np.zeros(a.nv) for a in task.arms))


def _within_limits(ctrl: QPController, torques: tuple[np.ndarray, ...]) -> bool:
    return all(
        bool(np.all(np.abs(tau) <= a.limits.torque * (1 + 1e-9)))
        for tau, a in zip(torques, ctrl.team.arms, strict=True)
    )


def test_priority_order_is_documented():
    """Squeeze gives way first, then tracking, internal-wrench bounds, joint limits and,
    last, the friction cones."""
    assert RELAXATION_ORDER == (
        Priority.SQUEEZE,
        Priority.TRACKING,
        Priority.INTERNAL_WRENCH,
        Priority.JOINT_LIMITS,
        Priority.FRICTION_CONE,
    )
    assert max(RELAXATION_ORDER) < Priority.HARD


def test_relaxing_a_feasible_problem_changes_nothing(panda_task):
    """Run through the relaxation stages (the hard solve forced to fail), a feasible QP
    reports no violated block and the hard solution; the slacks enter only the rows of
    the relaxable blocks."""
    ctrl = _controller(panda_task, squeeze=5.0)
    p = build_problem(ctrl.layout, ctrl.tick(0.0, _rest(panda_task)), ctrl.settings)
    rows = relaxable_rows(p)
    assert set(rows) == {Priority.SQUEEZE, Priority.INTERNAL_WRENCH, Priority.JOINT_LIMITS}
    for prio, (eq, ineq) in rows.items():
        for b in p.eq_blocks:
            assert np.all(np.isin(np.arange(b.start, b.stop), eq)) == (b.priority is prio)
        for b in p.in_blocks:
            assert np.all(np.isin(np.arange(b.start, b.stop), ineq)) == (b.priority is prio)
    solver = RelaxingSolver(lambda: make_solver(Backend.PROXQP))
    solver._solvers["hard"] = _Broken()
    res = solver.solve(p)
    assert res.level == 1 and res.relaxed == () and res.priorities == ()
    hard = make_solver(Backend.QUADPROG).solve(p)
    tau = np.concatenate(decode(ctrl.layout, ctrl.tick(0.0, _rest(panda_task)), hard.x).torques)
    tau_r = np.concatenate(
        decode(ctrl.layout, ctrl.tick(0.0, _rest(panda_task)), res.solution.x).torques
    )
    np.testing.assert_allclose(tau_r, tau, atol=1e-4 * np.max(np.abs(tau)))


def test_squeeze_gives_way_before_the_internal_bounds(panda_task):
    """A desired squeeze of 30 N with internal forces bounded at 10 N: the squeeze is
    relaxed, the bound holds, the torques are within limits."""
    ctrl = _controller(panda_task, squeeze=30.0, internal_force_max=10.0, internal_margin=0.0)
    out = ctrl.compute(0.0, _rest(panda_task))
    res = ctrl.last
    assert res is not None and res.level == 1
    assert res.relaxed == ("squeeze",)
    assert res.priorities == (Priority.SQUEEZE,)
    assert out.info["qp_relaxed"] == 1.0 and out.info["qp_failed"] == 0.0
    assert out.info["qp_relaxed_priorities"].tolist() == [1.0, 0.0, 0.0, 0.0, 0.0]
    internal = out.info["qp_internal_wrench"]
    assert np.max(np.abs(internal[:, :3])) <= 10.0 + 1e-5
    assert np.max(np.abs(internal[:, :3])) == pytest.approx(10.0, rel=1e-4)  # as close as allowed
    assert _within_limits(ctrl, out.torques)


def _null_space_spin(task: Assembly, factor: float) -> TeamState:
    """Arm 0 spinning in its null space (the hand still) at ``factor`` x its velocity limit."""
    arm = task.arms[0]
    q = task.q0[0]
    N = null_projector(arm.frame_jacobian(q))
    v = N @ np.ones(arm.nv)
    v *= factor * np.min(arm.limits.velocity / np.maximum(np.abs(v), 1e-12))
    qd = [v] + [np.zeros(a.nv) for a in task.arms[1:]]
    return TeamState(tuple(task.q0), tuple(qd))


def test_joint_limits_give_way_torque_limits_never(panda_task):
    """Arm 0 spinning in its null space at 5x its velocity limit, with a 1 ms horizon:
    braking within the velocity limit needs more torque than the joints have. The joint
    limits are relaxed, the commanded torques stay within their limits."""
    ctrl = _controller(panda_task, joint_limit_horizon=0.001)
    out = ctrl.compute(0.0, _null_space_spin(panda_task, 5.0))
    res = ctrl.last
    assert res is not None and res.found and res.level > 0
    assert "joint_limits" in res.relaxed
    assert out.info["qp_relaxed_priorities"][RELAXATION_ORDER.index(Priority.JOINT_LIMITS)] == 1
    assert _within_limits(ctrl, out.torques)
    assert out.info["qp_peak_ratio"] == pytest.approx(1.0, abs=1e-6)  # braking at the limit
    assert sum(a.iterations for a in res.attempts) < 3000  # no long hunt on infeasible QPs


def test_minimax_tracking_gives_way_before_torque_limits(panda_task):
    """The minimax QP asked for 200 m/s^2 (joint-limit and internal bounds off): the
    tracking equality is relaxed, t = 1 (the limits used as far as needed, none exceeded)."""
    ctrl = _controller(
        panda_task, cls=MinimaxQPController, joint_limits=False, internal_wrench_bounds=False
    )
    start = panda_task.scenario.object_pose.se3()
    ctrl.trajectory = lambda t: Reference(start.copy(), np.zeros(6), np.r_[200.0, 0, 0, 0, 0, 0])
    out = ctrl.compute(0.0, _rest(panda_task))
    res = ctrl.last
    assert res is not None and res.level == 1
    assert res.relaxed == ("tracking",)
    assert res.solution.x[ctrl.layout.t][0] == pytest.approx(1.0, abs=1e-6)
    assert _within_limits(ctrl, out.torques)
    tick = ctrl.tick(0.0, _rest(panda_task))
    a = decode(ctrl.layout, tick, res.solution.x).acceleration
    assert 0.0 < a[0] < 200.0  # as much of the acceleration as the limits allow


def test_tracking_gives_way_to_joint_limits(panda_task):
    """With the joint-limit bounds on, the same request is held back by them first
    (velocity limits over the horizon), not by the torques: tracking relaxed, t < 1."""
    ctrl = _controller(panda_task, cls=MinimaxQPController, internal_wrench_bounds=False)
    start = panda_task.scenario.object_pose.se3()
    ctrl.trajectory = lambda t: Reference(start.copy(), np.zeros(6), np.r_[200.0, 0, 0, 0, 0, 0])
    out = ctrl.compute(0.0, _rest(panda_task))
    res = ctrl.last
    assert res is not None and res.relaxed == ("tracking",)
    assert out.info["qp_peak_ratio"] < 0.9


_Broken = BrokenSolver


def test_failed_ticks_keep_the_last_feasible_torques(panda_task):
    """If nothing solves, the controller does not raise: it commands its last accepted
    torques (clipped to the limits) and counts the tick as failed."""
    ctrl = _controller(panda_task)
    state = _rest(panda_task)
    good = ctrl.compute(0.0, state).torques
    ctrl.solver = RelaxingSolver(_Broken)
    out = ctrl.compute(0.001, state)
    assert out.info["qp_failed"] == 1.0
    for a, b in zip(out.torques, good, strict=True):
        np.testing.assert_array_equal(a, b)
    # First tick ever failing: gravity and compensation, clipped.
    fresh = _controller(panda_task)
    fresh.solver = RelaxingSolver(_Broken)
    first = fresh.compute(0.0, state)
    assert _within_limits(fresh, first.torques) and first.info["qp_failed"] == 1.0
    assert fresh.relaxations == [(0.0, -1, ())]


def test_least_violation_point_is_used_if_the_second_stage_fails(panda_task):
    """If the best-within stage fails, the least-violation point is commanded (level 2):
    still within the torque limits."""
    ctrl = _controller(panda_task, squeeze=30.0, internal_force_max=10.0, internal_margin=0.0)
    solver = ctrl.solver
    solver._solvers["best"] = _Broken()
    out = ctrl.compute(0.0, _rest(panda_task))
    assert ctrl.last is not None and ctrl.last.level == 2
    assert ctrl.last.relaxed == ("squeeze",)
    assert out.info["qp_relaxed"] == 1.0 and out.info["qp_failed"] == 0.0
    assert _within_limits(ctrl, out.torques)


def test_summary_counts_relaxed_and_failed_ticks(panda_task):
    """``qp_relaxed_ticks``/``qp_failed_ticks`` and the per-priority counts come from the
    per-tick flags in the run log."""
    from types import SimpleNamespace

    T = 5
    mask = np.zeros((T, 4))
    mask[1, 0] = mask[2, 2] = 1.0
    log = SimpleNamespace(
        extra={
            "qp_iterations": np.arange(T, dtype=float)[:, None],
            "qp_solve_time_us": np.full((T, 1), 100.0),
            "qp_relaxed": np.array([0, 1, 1, 0, 0], dtype=float)[:, None],
            "qp_failed": np.array([0, 0, 0, 1, 0], dtype=float)[:, None],
            "qp_relaxed_priorities": mask,
        },
        internal_wrenches=np.zeros((T, 2, 6)),
        controller="qp",
    )
    s = qp_report(log, QPParams())  # type: ignore[arg-type]
    assert s["qp_iterations_median"] == 2.0
    assert s["qp_solve_time_median_us"] == 100.0
    assert (s["qp_relaxed_ticks"], s["qp_failed_ticks"]) == (2, 1)
    assert s["qp_relaxed_ticks_squeeze"] == 1 and s["qp_relaxed_ticks_internal_wrench"] == 1
    assert s["internal_bound_exceeded_ticks"] == 0


def _relaxed_minimax_problem(panda_task):
    """A minimax QP asked for 200 m/s^2 with every relaxable block on (tracking, internal
    wrench, joint limits): the tracking has to give way."""
    ctrl = _controller(panda_task, cls=MinimaxQPController)
    start = panda_task.scenario.object_pose.se3()
    ctrl.trajectory = lambda t: Reference(start.copy(), np.zeros(6), np.r_[200.0, 0, 0, 0, 0, 0])
    ctrl.fast = None
    tick = ctrl.tick(0.0, _rest(panda_task))
    return build_problem(ctrl.layout, tick, ctrl.settings)


def _both_orders(problem, backend: Backend):
    out = []
    for lowest_first in (True, False):
        solver = RelaxingSolver(lambda: make_solver(backend))
        solver.lowest_first = lowest_first
        out.append(solver.solve(problem))
    return out


@pytest.mark.parametrize("backend", [Backend.DAQP, Backend.PROXQP])
def test_lowest_priority_first_gives_the_full_sequence_answer(panda_task, backend):
    """The lowest priority's stage tried first (higher rows exact) reaches the answer of the
    full highest-first sequence, with three solves instead of five: same level, same
    relaxed block, the same point."""
    problem = _relaxed_minimax_problem(panda_task)
    assert len(relaxable_rows(problem)) == 3
    short, full = _both_orders(problem, backend)
    assert short.level == full.level == 1 and short.relaxed == full.relaxed == ("tracking",)
    assert len(short.attempts) == 3 and len(full.attempts) == 5
    np.testing.assert_allclose(short.solution.x, full.solution.x, rtol=0, atol=1e-7)


def test_lowest_priority_first_falls_back_to_the_full_sequence(panda_task):
    """Where the lowest priority alone cannot give way enough (the joint limits must, on an
    arm spinning at 5x its velocity limit), the full sequence runs and gives its answer."""
    ctrl = _controller(panda_task, joint_limit_horizon=0.001)
    ctrl.fast = None
    tick = ctrl.tick(0.0, _null_space_spin(panda_task, 5.0))
    problem = build_problem(ctrl.layout, tick, ctrl.settings)
    short, full = _both_orders(problem, Backend.PROXQP)
    assert short.relaxed == full.relaxed and "joint_limits" in short.relaxed
    assert not short.attempts[1].found  # the shortcut's stage: infeasible
    assert len(short.attempts) == len(full.attempts) + 1
    np.testing.assert_allclose(short.solution.x, full.solution.x, rtol=0, atol=1e-7)


def test_iteration_budget_does_not_read_the_clock(panda_task, monkeypatch):
    """With an iteration budget the answer does not depend on the machine's speed: a clock
    that jumps a second per reading (a slow, loaded machine) changes nothing; a budget too
    small for the relaxation cuts it, the same way every time."""
    import coop_qp.qp.relaxation as relaxation

    problem = _relaxed_minimax_problem(panda_task)

    def solve(budget: float):
        return RelaxingSolver(
            lambda: make_direct_solver(Backend.DAQP), iteration_budget=budget
        ).solve(problem, deadline=0.0)

    quiet = solve(1e-3)
    clock = iter(np.arange(1e6, 2e6, 1.0))
    monkeypatch.setattr(relaxation.time, "perf_counter", lambda: float(next(clock)))
    slow = solve(1e-3)
    assert quiet.level == slow.level == 1 and not quiet.budget_exceeded and not slow.budget_exceeded
    np.testing.assert_array_equal(quiet.solution.x, slow.solution.x)
    for _ in range(2):
        cut = solve(1e-9)
        assert cut.budget_exceeded and cut.level == -1 and len(cut.attempts) == 1
    with pytest.raises(ValueError, match="iteration_budget must be a positive time"):
        RelaxingSolver(lambda: make_solver(Backend.DAQP), iteration_budget=0.0)
