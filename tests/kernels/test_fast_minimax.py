"""The ``qp_minimax`` controller's fast path (its QP derived from the ``qp`` controller's
compiled build) against its readable reference path, with parameter cases derived from the
parameter dataclass; the path is asserted to have run, and a declining path is counted."""

from __future__ import annotations

import dataclasses
import enum

import numpy as np
import pytest

from coop_qp.controllers.fast_minimax import FAST_MINIMAX_PATH, FastMinimax
from coop_qp.controllers.qp import MinimaxQPController, MinimaxQPParams
from coop_qp.kernels import JIT
from coop_qp.models.team import TeamState
from coop_qp.qp.solver import Backend
from coop_qp.scenario.assembly import assemble
from coop_qp.scenario.task_file import load_scenario

needs_jit = pytest.mark.skipif(not JIT, reason="numba missing or COOP_QP_NO_JIT=1")
KEEP = {"time_budget"}  # a test never lets the budget cut a tick (the comparison is the law)


def _moved(f: dataclasses.Field) -> object:
    """A value of field ``f`` away from its default: a bool flipped, an enum's other member,
    a number halved, an unset float set, an unset point moved off the centre of mass."""
    d = f.default
    if isinstance(d, bool):
        return not d
    if isinstance(d, enum.Enum):
        return next(m for m in type(d) if m is not d)
    if isinstance(d, int):
        return max(d // 2, 1)
    if isinstance(d, float):
        return 0.5 * d
    if d is None and "float" in str(f.type):
        return 0.05
    if d is None:
        return (0.01, -0.02, 0.0)
    raise AssertionError(f"no moved value for {f.name} = {d!r}")


CASES = [f.name for f in dataclasses.fields(MinimaxQPParams) if f.name not in KEEP]


def _pair(task: str, **params: object) -> tuple[MinimaxQPController, MinimaxQPController]:
    """Two ``qp_minimax`` controllers of a task: the fast path and the reference."""
    sc = load_scenario(task)
    p = dataclasses.replace(MinimaxQPParams(), time_budget=10.0, **params)
    sc = dataclasses.replace(
        sc, controller=dataclasses.replace(sc.controller, type="qp_minimax", params=p)
    )
    fast, ref = assemble(sc).controller, assemble(sc).controller
    assert isinstance(fast, MinimaxQPController) and isinstance(ref, MinimaxQPController)
    ref.fast = None
    return fast, ref


def _states(ctrl: MinimaxQPController, rng: np.random.Generator, n: int) -> list[TeamState]:
    arms = ctrl.team.arms
    return [
        TeamState(
            tuple(a.home + rng.normal(0, 0.05, a.nv) for a in arms),
            tuple(rng.normal(0, 0.3, a.nv) for a in arms),
        )
        for _ in range(n)
    ]


def _compare(fast: MinimaxQPController, ref: MinimaxQPController, states: list[TeamState]) -> None:
    """Every QP matrix to 1e-12, the relaxation level and the torques to 1e-7 of the limits
    (DAQP on Hessians with condition numbers of 1e10: docs/performance.md), 1e-5 on a
    relaxed tick (least-violation stages, nearly linear programs accepted at the KKT
    check's 1e-6)."""
    fast.reset(states[0])
    ref.reset(states[0])
    fast.recorder, ref.recorder = [], []
    for k, s in enumerate(states):
        a, b = fast.compute(0.05 * k, s), ref.compute(0.05 * k, s)
        pa, pb = fast.recorder[-1], ref.recorder[-1]
        for name in ("H", "g", "A", "b", "C", "l", "u", "lb", "ub"):
            x, y = getattr(pa, name), getattr(pb, name)
            fin = np.isfinite(y)
            assert np.array_equal(fin, np.isfinite(x)), name
            scale = max(1.0, float(np.max(np.abs(y[fin]), initial=0.0)))
            assert np.max(np.abs(x[fin] - y[fin]), initial=0.0) <= 1e-12 * scale, name
        assert pa.eq_blocks == pb.eq_blocks and pa.in_blocks == pb.in_blocks
        assert pa.variables == pb.variables
        assert fast.last is not None and ref.last is not None
        assert fast.last.level == ref.last.level and fast.last.relaxed == ref.last.relaxed
        atol = 1e-7 if ref.last.level == 0 else 1e-5
        for ta, tb, arm in zip(a.torques, b.torques, fast.team.arms, strict=True):
            lim = arm.limits.torque
            np.testing.assert_allclose(ta / lim, tb / lim, rtol=0, atol=atol)
        assert set(a.info) == set(b.info)


@needs_jit
@pytest.mark.parametrize("field", CASES)
def test_fast_minimax_equals_the_reference_every_field_moved(field, rng):
    """With each parameter moved from its default, the fast path either runs (and equals
    the reference: matrices to 1e-12, torques to 1e-7 of the limits, every tick built by
    it) or declines at construction, naming why, and the reference runs every tick."""
    f = next(f for f in dataclasses.fields(MinimaxQPParams) if f.name == field)
    fast, ref = _pair("heavy_two_panda", **{field: _moved(f)})
    states = _states(fast, rng, 4)
    if fast.fast is None:
        assert fast.fast_path is None and fast.fast_path_refusal
        _ = [fast.compute(0.0, s) for s in states]
        assert fast.reference_ticks == len(states)
        return
    assert isinstance(fast.fast, FastMinimax) and fast.fast_path == FAST_MINIMAX_PATH
    assert fast.fast_path_refusal is None
    _compare(fast, ref, states)
    assert fast.fast.ticks == len(states) and fast.reference_ticks == 0
    assert ref.reference_ticks == len(states)


@needs_jit
@pytest.mark.parametrize("task", ["two_panda_box", "two_ur5_box", "adaptive_two_panda"])
def test_fast_minimax_equals_the_reference_on_tasks(task, rng):
    """On two Pandas, two UR5s (no null space) and the adaptive task's believed object, the
    fast path equals the reference (matrices, relaxation, torques) and computed every tick."""
    fast, ref = _pair(task)
    assert fast.fast is not None, fast.fast_path_refusal
    states = _states(fast, rng, 5)
    _compare(fast, ref, states)
    assert isinstance(fast.fast, FastMinimax) and fast.fast.ticks == len(states)


@needs_jit
def test_a_relaxed_tick_runs_the_fast_path():
    """Asked for 200 m/s^2 the tracking gives way on the fast path as on the reference (same
    relaxed block, the same peak ratio t, torques within 1e-5 of the limits)."""
    fast, ref = _pair("two_panda_box", joint_limits=False)
    start = load_scenario("two_panda_box").object_pose.se3()
    from coop_qp.models.trajectory import Reference

    for c in (fast, ref):
        c.trajectory = lambda t: Reference(start.copy(), np.zeros(6), np.r_[200.0, 0, 0, 0, 0, 0])
    task = assemble(load_scenario("two_panda_box"), "qp_minimax")
    rest = TeamState(tuple(task.q0), tuple(np.zeros_like(q) for q in task.q0))
    _compare(fast, ref, [rest, rest])
    assert fast.last is not None and fast.last.relaxed == ("tracking",)
    assert ref.last is not None
    t = fast.layout.t
    assert fast.last.solution.x[t][0] == pytest.approx(ref.last.solution.x[t][0], abs=1e-6)
    assert isinstance(fast.fast, FastMinimax) and fast.fast.ticks == 2


@needs_jit
def test_a_declining_fast_path_is_counted(monkeypatch, rng):
    """When the compiled build declines every tick, the reference computes them, and
    ``reference_ticks`` says how many (so the equivalence tests above cannot pass with a
    path that never ran: they assert its tick count)."""
    fast, _ = _pair("two_panda_box")
    assert isinstance(fast.fast, FastMinimax)
    monkeypatch.setattr(FastMinimax, "problem", lambda self, t, state, q_posture, offset=None: None)
    states = _states(fast, rng, 3)
    fast.reset(states[0])
    for s in states:
        fast.compute(0.0, s)
    assert fast.fast.ticks == 0 and fast.reference_ticks == 3


def test_minimax_solver_and_budget_defaults(panda_task):
    """``solver = "auto"`` runs DAQP for every stage of ``qp_minimax``, its default budget
    is 1 ms like ``qp``'s, counted in solver iterations (no deadline)."""
    ctrl = MinimaxQPController(panda_task.team, panda_task.trajectory)
    assert ctrl.params.time_budget == 1e-3
    assert ctrl.backends == (Backend.DAQP, Backend.DAQP)
    assert ctrl.solver.iteration_budget == 1e-3
    proxqp = MinimaxQPController(
        panda_task.team, panda_task.trajectory, MinimaxQPParams(solver=Backend.PROXQP)
    )
    assert proxqp.backends == (Backend.PROXQP, Backend.PROXQP)
