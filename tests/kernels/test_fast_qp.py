"""The QP controller's compiled fast path against its readable reference path, the
compiled KKT check against numpy's, the fallback where the fast path does not apply, and
the time budget on a hostile task file."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from coop_qp.api import run
from coop_qp.controllers.qp import MinimaxQPController, QPController, QPParams
from coop_qp.exceptions import StateError
from coop_qp.kernels import JIT
from coop_qp.kernels.kkt import kkt
from coop_qp.kernels.qp_build import build_qp
from coop_qp.models.team import TeamState
from coop_qp.qp.cooperative.layout import TorqueFormulation
from coop_qp.qp.problem import Residuals
from coop_qp.qp.solver import Backend
from coop_qp.scenario.assembly import assemble
from coop_qp.scenario.task_file import load_scenario

DATA = Path(__file__).parents[1] / "data"
needs_jit = pytest.mark.skipif(not JIT, reason="numba missing or COOP_QP_NO_JIT=1")


def _recorded_states(name: str, count: int = 25) -> list[tuple[float, TeamState]]:
    """States of two 7-joint arms recorded in ``qp_states.npz`` (stacked q, qd per tick)."""
    with np.load(DATA / "qp_states.npz") as d:
        t, q, qd = d[f"{name}/t"], d[f"{name}/q"], d[f"{name}/qd"]
    assert q.shape[1] == 14
    return [
        (float(t[k]), TeamState(tuple(np.split(q[k], 2)), tuple(np.split(qd[k], 2))))
        for k in np.linspace(0, len(t) - 1, count).astype(int)
    ]


def _pair(task: str, **params: object) -> tuple[QPController, QPController]:
    """Two controllers of a task: the fast path and the reference (fast = None)."""
    sc = load_scenario(task)
    base = sc.controller.params if isinstance(sc.controller.params, QPParams) else QPParams()
    p = dataclasses.replace(base, time_budget=10.0, **params)  # no budget cut in a test
    sc = dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, type="qp", params=p))
    fast = assemble(sc).controller
    ref = assemble(sc).controller
    assert isinstance(fast, QPController) and isinstance(ref, QPController)
    ref.fast = None
    return fast, ref


def _random_states(ctrl: QPController, rng: np.random.Generator, n: int) -> list[TeamState]:
    arms = ctrl.team.arms
    return [
        TeamState(
            tuple(a.home + rng.normal(0, 0.05, a.nv) for a in arms),
            tuple(rng.normal(0, 0.3, a.nv) for a in arms),
        )
        for _ in range(n)
    ]


@needs_jit
@pytest.mark.parametrize(
    ("task", "params"),
    [
        ("heavy_two_panda", {}),
        ("heavy_two_panda", {"solver": Backend.PROXQP}),
        ("two_panda_box", {"joint_limits": False}),
        ("two_panda_box", {"internal_wrench_bounds": False, "posture_weight": 0.0}),
        ("two_ur5_box", {}),
    ],
)
def test_fast_qp_equals_the_reference(task, params, rng):
    """Every QP matrix of the fast path equals the reference builder's to 1e-12 and the
    commanded torques agree to 1e-8 of the torque limits (the QP's own units), on random
    states; with ProxQP to 1e-9 N m as well. DAQP (the default) is an active-set solver
    and these QPs' Hessians have condition numbers of 1e10 and more (posture weight 0
    leaves the null space to the 1e-6 regularization): between matrices equal to 1e-12 its
    answers move by up to 3e-9 of the limits (quadprog's by 1e-6)."""
    fast, ref = _pair(task, **params)
    assert fast.fast is not None, fast.fast_path_refusal
    states = _random_states(fast, rng, 12)
    fast.reset(states[0])
    ref.reset(states[0])
    fast.recorder, ref.recorder = [], []
    for k, s in enumerate(states):
        t = 0.05 * k
        a, b = fast.compute(t, s), ref.compute(t, s)
        pa, pb = fast.recorder[-1], ref.recorder[-1]
        for name in ("H", "g", "A", "b", "C", "l", "u", "lb", "ub"):
            x, y = getattr(pa, name), getattr(pb, name)
            fin = np.isfinite(y)
            assert np.array_equal(fin, np.isfinite(x)), name
            scale = max(1.0, float(np.max(np.abs(y[fin]), initial=0.0)))
            assert np.max(np.abs(x[fin] - y[fin]), initial=0.0) <= 1e-12 * scale, name
        assert [blk.name for blk in pa.in_blocks] == [blk.name for blk in pb.in_blocks]
        assert fast.last.level == ref.last.level
        for ta, tb, arm in zip(a.torques, b.torques, fast.team.arms, strict=True):
            lim = arm.limits.torque
            np.testing.assert_allclose(ta / lim, tb / lim, rtol=0, atol=1e-8)
            if fast.backends[0] is Backend.PROXQP:
                np.testing.assert_allclose(ta, tb, rtol=1e-9, atol=1e-9)
        assert set(a.info) == set(b.info)
        assert a.info["qp_peak_ratio"] == pytest.approx(b.info["qp_peak_ratio"], abs=1e-8)
        np.testing.assert_allclose(
            a.info["qp_internal_wrench"], b.info["qp_internal_wrench"], atol=1e-8
        )


@needs_jit
def test_fast_qp_on_recorded_heavy_states():
    """On joint states recorded from a closed-loop run of the heavy task (10 kg), torques
    of both paths agree to 1e-9 N m tick after tick."""
    fast, ref = _pair("heavy_two_panda")
    states = _recorded_states("heavy10")
    fast.reset(states[0][1])
    ref.reset(states[0][1])
    for t, s in states:
        for ta, tb in zip(fast.compute(t, s).torques, ref.compute(t, s).torques, strict=True):
            np.testing.assert_allclose(ta, tb, rtol=1e-9, atol=1e-9)


def test_fast_path_declines_what_it_does_not_cover(panda_task, three_arm_task):
    """Minimax, explicit torques, a squeeze and arms with dry friction run the reference
    path, and say why."""
    team, traj = panda_task.team, panda_task.trajectory
    cases = {
        "variant qp_minimax": MinimaxQPController(team, traj),
        "explicit torques": QPController(team, traj, QPParams(torques=TorqueFormulation.EXPLICIT)),
        "a desired squeeze": QPController(team, traj, QPParams(squeeze=5.0)),
    }
    if JIT:
        for reason, ctrl in cases.items():
            assert ctrl.fast is None and ctrl.fast_path_refusal == reason
        xarm = QPController(three_arm_task.team, three_arm_task.trajectory)
        assert xarm.fast is None and "dry friction" in (xarm.fast_path_refusal or "")
    else:
        assert QPController(team, traj).fast_path_refusal is not None


@needs_jit
def test_fast_path_hands_bad_states_to_the_reference():
    """A state of the wrong size or with a NaN makes the fast path decline: the controller
    raises the reference's StateError naming the arm, not a numba or LinAlg error."""
    fast, _ = _pair("heavy_two_panda")
    assert fast.fast is not None
    q0 = [a.home for a in fast.team.arms]
    fast.reset(TeamState(tuple(q0), tuple(np.zeros_like(q) for q in q0)))
    short = TeamState((q0[0][:6], q0[1]), (np.zeros(6), np.zeros(7)))
    nan = TeamState((np.full(7, np.nan), q0[1]), (np.zeros(7), np.zeros(7)))
    for bad in (short, nan):
        with pytest.raises(StateError, match="left: q must be 7 finite values"):
            fast.compute(0.1, bad)
    assert fast.compute(0.1, TeamState(tuple(q0), tuple(np.zeros(7) for _ in q0))).torques


def test_compiled_kkt_equals_numpy(rng):
    """The compiled KKT residuals equal the numpy reference (also interpreted), NaN stays NaN."""
    from coop_qp.qp import problem as qp_problem

    fast, _ = _pair("two_panda_box")
    fast.recorder = []
    s = _random_states(fast, rng, 1)[0]
    fast.reset(s)
    fast.compute(0.0, s)
    p = fast.recorder[-1]
    sol = fast.last.solution
    for x, y, z, zb in [
        (sol.x, sol.y, sol.z, sol.z_box),
        (
            rng.normal(size=p.n),
            rng.normal(size=p.n_eq),
            rng.normal(size=p.n_in),
            rng.normal(size=p.n),
        ),
    ]:
        args = (p.H, p.g, p.A, p.b, p.C, p.l, p.u, p.lb, p.ub, x, y, z, zb)
        compiled = Residuals(*kkt(*args))
        interpreted = Residuals(*kkt.py_func(*args))
        saved = qp_problem.JIT
        try:
            qp_problem.JIT = False
            reference = qp_problem.kkt_residuals(p, x, y, z, zb)
        finally:
            qp_problem.JIT = saved
        for r in (compiled, interpreted):
            for f in ("primal", "dual", "complementarity", "scale"):
                assert getattr(r, f) == pytest.approx(getattr(reference, f), rel=1e-12, abs=1e-15)
    x = sol.x.copy()
    x[0] = np.nan
    assert np.isnan(
        kkt(p.H, p.g, p.A, p.b, p.C, p.l, p.u, p.lb, p.ub, x, sol.y, sol.z, sol.z_box)[0]
    )


@needs_jit
def test_interpreted_build_kernel_equals_compiled(rng):
    """The build kernel run as plain Python (COOP_QP_NO_JIT) fills the same matrices."""
    fast, _ = _pair("heavy_two_panda")
    f = fast.fast
    assert f is not None
    s = _random_states(fast, rng, 1)[0]
    f.problem(0.3, s, [a.home for a in fast.team.arms])
    compiled = f.snapshot()
    H_before = compiled.H.copy()
    saved = build_qp
    try:
        import coop_qp.controllers.fast_qp as mod

        mod.build_qp = build_qp.py_func
        f.problem(0.3, s, [a.home for a in fast.team.arms])
    finally:
        mod.build_qp = saved
    interpreted = f.snapshot()
    for name in ("H", "g", "A", "b", "C", "l", "u"):
        np.testing.assert_allclose(
            getattr(interpreted, name), getattr(compiled, name), rtol=0, atol=1e-12
        )
    np.testing.assert_array_equal(H_before, compiled.H)


@pytest.mark.slow
@pytest.mark.parametrize("solver", [Backend.PROXQP, Backend.AUTO])
def test_time_budget_bounds_a_hostile_task(solver: Backend):
    """A tiny internal-force bound with a squeeze equality (relaxation every tick, tens of
    ms per tick without a budget): with a 1 ms budget every tick is counted in
    budget_exceeded_ticks and the solves stay bounded: within a few budgets with ProxQP for
    every stage (the file's choice: ProxQP cannot be interrupted), within about the budget
    with the default (DAQP, then ProxQP stages)."""
    sc = load_scenario(DATA / "hostile_squeeze.toml")
    params = dataclasses.replace(sc.controller.params, solver=solver)
    sc = dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, params=params))
    r = run(sc, duration=0.06)
    m = r.metrics
    # A tick the budget cut before any relaxation level solved commands the fallback and
    # counts as a failed QP tick: the status says so (controller_failed), the run goes on;
    # the 0.01 N bound, relaxed on every tick, is broken as measured (bound_exceeded, listed).
    assert m.ticks == 60
    assert m.status == "ok" or (
        m.status == "controller_failed"
        and m.status_detail.split("; ")[0].endswith("failed QP ticks")
    )
    assert m.extra["budget_exceeded_ticks"] >= 0.9 * m.ticks
    solve = r.log.extra["qp_solve_time_us"].reshape(-1)[1:]
    # Unbudgeted, this task takes 60-90 ms per tick; the caps hold it to a few budgets with
    # ProxQP, to about the budget with DAQP (measured over these 60 ticks: medians 0.7 and
    # 0.5 ms; generous here: the machine running the tests may be shared).
    assert np.median(solve) < (5000.0 if solver is Backend.PROXQP else 2000.0)
