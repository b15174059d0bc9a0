"""The QP controller's blocks path (controllers/fast_qp.py) against the readable builder,
on every kind of shipped team and with every parameter moved from its default (compiled
with numba, interpreted without: the same tests run); the compiled KKT check against
numpy's; the fallback where the blocks do not apply; the time budget on a hostile task."""

from __future__ import annotations

import dataclasses
from enum import Enum
from pathlib import Path

import numpy as np
import pytest
from fast_paths import with_blocks

from coop_qp.api import run
from coop_qp.controllers.fast_qp import PATH_NAME
from coop_qp.controllers.qp import QPController, QPParams
from coop_qp.exceptions import StateError
from coop_qp.kernels import JIT
from coop_qp.kernels.kkt import kkt
from coop_qp.models.team import TeamState
from coop_qp.qp.cooperative import blocks
from coop_qp.qp.cooperative.layout import TorqueFormulation
from coop_qp.qp.problem import Residuals
from coop_qp.qp.solver import Backend
from coop_qp.scenario.assembly import Assembly, assemble
from coop_qp.scenario.task_file import load_scenario

DATA = Path(__file__).parents[1] / "data"
needs_jit = pytest.mark.skipif(not JIT, reason="numba missing or COOP_QP_NO_JIT=1")
NO_JIT = "the kernels are not compiled (numba missing or COOP_QP_NO_JIT=1)"


@pytest.fixture(scope="module")
def pads_task() -> Assembly:
    return assemble(load_scenario("two_panda_pads"))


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
    """Two controllers of a task: the blocks path and the readable builder (fast = None)."""
    sc = load_scenario(task)
    base = sc.controller.params if isinstance(sc.controller.params, QPParams) else QPParams()
    p = dataclasses.replace(base, time_budget=10.0, **params)  # no budget cut in a test
    sc = dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, type="qp", params=p))
    a = assemble(sc)
    return _controllers(a.team, a.trajectory, p)


def _controllers(team, trajectory, params: QPParams) -> tuple[QPController, QPController]:
    fast = with_blocks(QPController(team, trajectory, params))
    ref = QPController(team, trajectory, params)
    ref.fast = None
    return fast, ref


def _random_states(
    ctrl: QPController, rng: np.random.Generator, n: int, spread: float = 1.0
) -> list[TeamState]:
    """Joint states near home (0.05 rad, 0.3 rad/s times ``spread``)."""
    arms = ctrl.team.arms
    return [
        TeamState(
            tuple(a.home + rng.normal(0, 0.05 * spread, a.nv) for a in arms),
            tuple(rng.normal(0, 0.3 * spread, a.nv) for a in arms),
        )
        for _ in range(n)
    ]


def _same_tick(
    fast: QPController, ref: QPController, t: float, s: TeamState, solved_only: bool = False
) -> None:
    """One tick of both: every QP matrix equal to 1e-12 of its scale, the same relaxation
    level, torques equal to 1e-8 of the torque limits, the same diagnostics. The wrist
    sensors read the last plan with an error of a few newtons (the wrench feedback's
    input); the outer loop's state is copied first: each controller's offset follows its
    own last plan. ``solved_only``: compare the answers only where both hard QPs solved
    (the matrices always)."""
    if fast._planned is not None:
        error = np.sin(np.arange(fast._planned.size) + t)  # [N; N m], deterministic
        s = dataclasses.replace(s, grasp_wrenches=(fast._planned + 3.0 * error).reshape(-1, 6))
    ref._planned = None if fast._planned is None else fast._planned.copy()
    ref.wrench_offset = fast.wrench_offset.copy()
    ref._t_prev = fast._t_prev
    fast.recorder, ref.recorder = [], []
    a, b = fast.compute(t, s), ref.compute(t, s)
    pa, pb = fast.recorder[-1], ref.recorder[-1]
    for name in ("H", "g", "A", "b", "C", "l", "u", "lb", "ub"):
        x, y = getattr(pa, name), getattr(pb, name)
        assert x.shape == y.shape, name
        fin = np.isfinite(y)
        assert np.array_equal(fin, np.isfinite(x)), name
        scale = max(1.0, float(np.max(np.abs(y[fin]), initial=0.0)))
        assert np.max(np.abs(x[fin] - y[fin]), initial=0.0) <= 1e-12 * scale, name
    assert [(k.name, k.start, k.stop) for k in pa.in_blocks] == [
        (k.name, k.start, k.stop) for k in pb.in_blocks
    ]
    if solved_only and (fast.last.level != 0 or ref.last.level != 0):
        return
    assert fast.last.level == ref.last.level
    # A relaxed tick's answer comes from ProxQP's least-violation stages (nearly linear,
    # ill-conditioned programs): between matrices equal to 1e-12 it moves by up to 3e-7.
    atol = 1e-8 if fast.last.level == 0 else 1e-6
    for ta, tb, arm in zip(a.torques, b.torques, fast.team.arms, strict=True):
        lim = arm.limits.torque
        np.testing.assert_allclose(ta / lim, tb / lim, rtol=0, atol=atol)
    assert set(a.info) == set(b.info)
    assert a.info["qp_peak_ratio"] == pytest.approx(b.info["qp_peak_ratio"], abs=atol)
    for key in ("qp_internal_wrench", "qp_grasp_wrenches"):
        np.testing.assert_allclose(a.info[key], b.info[key], atol=1e-4 if atol > 1e-8 else 1e-6)


def _assert_blocks_ran(ctrl: QPController) -> None:
    """The blocks built every tick: compiled (fast_path set) where numba runs them."""
    assert ctrl.fast is not None and ctrl.reference_ticks == 0
    if JIT:
        assert ctrl.fast_path == PATH_NAME and ctrl.fast_path_refusal is None
        assert ctrl.fast._build is not blocks.build_weighted.py_func


@pytest.mark.parametrize(
    "task", ["heavy_two_panda", "two_panda_box", "two_ur5_box", "two_panda_pads", "three_arm_box"]
)
def test_blocks_equal_the_readable_builder(task, rng):
    """On every kind of shipped team (welds; friction pads with the wrench feedback and the
    cones; the xArm's dry friction), every QP matrix of the blocks path equals the readable
    builder's to 1e-12 and the torques agree to 1e-8 of the limits, tick after tick, and the
    compiled blocks ran (no tick fell back to the readable builder)."""
    fast, ref = _pair(task)
    states = _random_states(fast, rng, 4)
    fast.reset(states[0])
    ref.reset(states[0])
    for k, s in enumerate(states):
        _same_tick(fast, ref, 0.05 * k, s)
    _assert_blocks_ran(fast)


def _toggled(field: dataclasses.Field, default: object) -> object:
    """A valid value of a :class:`QPParams` field other than its default."""
    if field.name == "time_budget":
        return 20.0  # no budget cut in a test
    if isinstance(default, bool):
        return not default
    if isinstance(default, Enum):
        return next(m for m in type(default) if m is not default)
    if isinstance(default, int):
        return 2 * default
    if isinstance(default, float):
        return 0.5 * default if field.name.endswith("margin") else 2.0 * default
    if default is None:
        return {"operational_point": np.array([0.02, -0.01, 0.01]), "internal_margin": 0.05,
                "squeeze": 5.0, "wrench_feedback": 10.0}[field.name]  # fmt: skip
    raise AssertionError(f"no toggle for {field.name}={default!r}: add one")


# What the blocks do not cover: the readable builder runs, and the controller says why.
REFUSED = {"squeeze": "a desired squeeze", "torques": "explicit torques"}


@pytest.mark.parametrize("task", ["two_panda_box", "two_panda_pads"])
@pytest.mark.parametrize("field", [f.name for f in dataclasses.fields(QPParams)])
def test_every_parameter_moved_from_its_default(task, field, rng, request):
    """Every field of QPParams, moved from its default (the cases come from the dataclass):
    the blocks path builds the same QP as the readable builder, or declines with its
    reason (a squeeze, explicit torques) and then runs no block at all."""
    a = request.getfixturevalue("pads_task" if task.endswith("pads") else "panda_task")
    f = next(f for f in dataclasses.fields(QPParams) if f.name == field)
    default = getattr(QPParams(), field)
    params = dataclasses.replace(QPParams(time_budget=20.0), **{field: _toggled(f, default)})
    if field in REFUSED:
        ctrl = QPController(a.team, a.trajectory, params)
        assert ctrl.fast is None and ctrl.fast_path is None
        assert ctrl.fast_path_refusal == (REFUSED[field] if JIT else NO_JIT)
        return
    fast, ref = _controllers(a.team, a.trajectory, params)
    # Some random states of the pads task are near infeasible, where the relaxations of two
    # equal QPs (to 1e-12) part (one at level 1, one failed: ill-conditioned least-violation
    # stages): the answers are compared where both hard QPs solved.
    states = _random_states(fast, rng, 2, spread=0.3)
    fast.reset(states[0])
    ref.reset(states[0])
    for k, s in enumerate(states):
        _same_tick(fast, ref, 0.3 + 0.05 * k, s, solved_only=True)
    _assert_blocks_ran(fast)


def test_dry_friction_compensation_off(three_arm_task, rng):
    """The xArm's dry friction with its compensation off (damping still cancelled): the
    same QP as the readable builder."""
    params = QPParams(time_budget=20.0, friction_compensation=False)
    fast, ref = _controllers(three_arm_task.team, three_arm_task.trajectory, params)
    states = _random_states(fast, rng, 2)
    fast.reset(states[0])
    ref.reset(states[0])
    for k, s in enumerate(states):
        _same_tick(fast, ref, 0.4 + 0.05 * k, s)
    _assert_blocks_ran(fast)


def test_a_declining_block_is_counted_and_the_readable_builder_answers(rng):
    """A build that declines (a block replaced by one that returns False) is counted in
    reference_ticks, and the tick is the readable builder's: so the equivalence tests above,
    which assert no such tick, fail when the compiled blocks do not run."""
    fast, ref = _pair("heavy_two_panda")
    s = _random_states(fast, rng, 1)[0]
    fast.reset(s)
    ref.reset(s)
    assert fast.fast is not None
    fast.fast._build = lambda *args: False
    a, b = fast.compute(0.2, s), ref.compute(0.2, s)
    assert fast.reference_ticks == 1
    for ta, tb in zip(a.torques, b.torques, strict=True):
        np.testing.assert_array_equal(ta, tb)
    with pytest.raises(AssertionError):
        _assert_blocks_ran(fast)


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
    _assert_blocks_ran(fast)


def test_fast_path_declines_what_it_does_not_cover(panda_task):
    """Explicit torques and a squeeze run the readable builder, say why, and count its
    ticks (``qp_minimax`` has its own fast path: tests/kernels/test_fast_minimax.py)."""
    team, traj = panda_task.team, panda_task.trajectory
    cases = {
        "explicit torques": QPController(team, traj, QPParams(torques=TorqueFormulation.EXPLICIT)),
        "a desired squeeze": QPController(team, traj, QPParams(squeeze=5.0)),
    }
    state = TeamState(tuple(panda_task.q0), tuple(np.zeros(q.size) for q in panda_task.q0))
    for reason, ctrl in cases.items():
        assert ctrl.fast is None and ctrl.fast_path is None
        assert ctrl.fast_path_refusal == (reason if JIT else NO_JIT)
        ctrl.reset(state)
        ctrl.compute(0.0, state)
        assert ctrl.reference_ticks == 1  # every tick of the readable builder is counted


@needs_jit
def test_every_shipped_qp_path_is_compiled(three_arm_task, request):
    """Welds, pads (wrench feedback on) and dry friction: the qp controller of every kind
    of shipped team takes the compiled path."""
    for a in (request.getfixturevalue("panda_task"), request.getfixturevalue("pads_task"),
              three_arm_task):  # fmt: skip
        ctrl = QPController(a.team, a.trajectory)
        assert ctrl.fast_path == PATH_NAME and ctrl.fast_path_refusal is None


def test_fast_path_hands_bad_states_to_the_reference():
    """A state of the wrong size or with a NaN makes the blocks decline: the controller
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


@pytest.mark.slow
@needs_jit
@pytest.mark.parametrize("task", ["two_panda_pads", "three_arm_box", "heavy_two_panda"])
def test_closed_loop_runs_no_reference_tick(task):
    """In MuJoCo closed loop (pads with the wrench feedback, dry friction, welds) the qp
    controller computes every tick by the compiled blocks, and the run is ok."""
    r = run(task, controller="qp", duration=0.05)
    ctrl = r.assembly.controller
    assert isinstance(ctrl, QPController)
    assert r.metrics.status == "ok"
    assert ctrl.fast_path == PATH_NAME and ctrl.reference_ticks == 0
