"""The whole-body QP's model against independent computations: Pinocchio's constrained
dynamics of the whole team, the package's internal-wrench decomposition, the closed-form
alpha allocation, finite kinematics."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from constrained import build_team_model, consistent_velocities

from coop_qp.allocators import AlphaAllocator
from coop_qp.arms.robot import JointLimits
from coop_qp.controllers.augmented_object import AugmentedObjectController
from coop_qp.controllers.qp import MinimaxQPController, QPController, QPParams
from coop_qp.models.grasp import non_squeezing_projector, split_wrenches
from coop_qp.models.team import TeamState
from coop_qp.models.trajectory import Reference
from coop_qp.qp.cooperative.constraints import joint_limit_accelerations, squeeze_wrenches
from coop_qp.qp.cooperative.costs import null_projector
from coop_qp.qp.cooperative.formulation import build_problem, decode
from coop_qp.qp.cooperative.layout import TorqueFormulation
from coop_qp.qp.cooperative.model import independent_rows, rotate_projector
from coop_qp.qp.solver import Backend, make_solver
from coop_qp.scenario.assembly import Assembly, assemble
from coop_qp.scenario.task_file import load_scenario

TASKS = ["panda_task", "ur5_task", "three_arm_task"]


def _moving_state(task: Assembly, rng: np.random.Generator, scale: float = 0.3) -> TeamState:
    """Every arm moving consistently with one random object twist (rigid grasps)."""
    pose = task.scenario.object_pose.se3()
    twist = rng.normal(0.0, scale, 6)
    hand_twists = []
    for g in task.team.grasps:
        r = (pose * g).translation - pose.translation
        t = twist.copy()
        t[:3] += np.cross(twist[3:], r)
        hand_twists.append(t)
    qd = consistent_velocities(task.arms, task.q0, hand_twists, rng)
    return TeamState(tuple(task.q0), tuple(qd))


def _controller(task: Assembly, cls: type[QPController] = QPController, **params: object):
    ctrl = cls(task.team, task.trajectory, dataclasses.replace(QPParams(), **params))
    ctrl.reset(TeamState(tuple(task.q0), tuple(np.zeros(a.nv) for a in task.arms)))
    return ctrl


def _reference_offset(task: Assembly, t: float, dp: np.ndarray) -> object:
    """The task's trajectory, shifted by ``dp`` [m] so that the PD task asks for motion."""
    base = task.trajectory

    def traj(time: float) -> Reference:
        ref = base(time)
        pose = ref.pose.copy()
        pose.translation = pose.translation + dp
        return Reference(pose, ref.twist, ref.acceleration)

    return traj


@pytest.mark.parametrize("task_name", TASKS)
def test_qp_solution_is_the_closed_chain_dynamics(request, rng, task_name):
    """The QP's torques, applied to Pinocchio's constrained dynamics of the whole team (one
    model, 6-D rigid contacts, no operational-space terms), give the QP's joint and object
    accelerations (<= 1e-6 relative)."""
    task = request.getfixturevalue(task_name)
    tm = build_team_model(task.arms, task.scenario.object, task.team.grasps)
    ctrl = _controller(task)
    ctrl.trajectory = _reference_offset(task, 0.0, np.array([0.01, -0.005, 0.008]))
    solver = make_solver(Backend.QUADPROG)
    for _ in range(3):
        state = _moving_state(task, rng)
        tick = ctrl.tick(0.0, state)
        sol = solver.solve(build_problem(ctrl.layout, tick, ctrl.settings))
        assert sol.found
        d = decode(ctrl.layout, tick, sol.x)
        rigid = [tau - arm.compensation for tau, arm in zip(d.torques, tick.arms, strict=True)]
        obj = task.team.object_state(task.team.hand_terms(state)[0], 0)
        R = obj.pose.rotation
        quat = pin.Quaternion(R)
        qfull = np.concatenate([obj.pose.translation, [quat.x, quat.y, quat.z, quat.w], *state.q])
        vfull = np.concatenate([R.T @ obj.twist[:3], R.T @ obj.twist[3:], *state.qd])
        ddq = pin.constraintDynamics(
            tm.model,
            tm.data,
            qfull,
            vfull,
            np.concatenate([np.zeros(6), *rigid]),
            tm.constraints,
            tm.datas,
            pin.ProximalSettings(1e-14, 1e-12, 200),
        )
        for i, dofs in enumerate(tm.arm_dofs):
            qdd = ddq[dofs]
            assert np.linalg.norm(d.accelerations[i] - qdd) <= 1e-6 * max(np.linalg.norm(qdd), 1)
        w_loc = R.T @ obj.twist[3:]
        v_loc = R.T @ obj.twist[:3]
        a0 = ddq[:3] + np.cross(w_loc, v_loc)
        c = ctrl.point
        a_point = a0 + np.cross(ddq[3:6], c) + np.cross(w_loc, np.cross(w_loc, c))
        a_ref = np.concatenate([R @ a_point, R @ ddq[3:6]])
        assert np.linalg.norm(d.acceleration - a_ref) <= 1e-6 * np.linalg.norm(a_ref)


def test_eliminated_and_explicit_torques_agree(panda_task, rng):
    """Torques as variables or substituted by the dynamics: the same optimum (1e-8)."""
    ref = make_solver(Backend.QUADPROG)
    state = _moving_state(panda_task, rng)
    out = []
    for torques in TorqueFormulation:
        ctrl = _controller(panda_task, torques=torques)
        ctrl.trajectory = _reference_offset(panda_task, 0.0, np.array([0.02, 0.0, 0.01]))
        tick = ctrl.tick(0.0, state)
        sol = ref.solve(build_problem(ctrl.layout, tick, ctrl.settings))
        out.append(np.concatenate(decode(ctrl.layout, tick, sol.x).torques))
    np.testing.assert_allclose(out[0], out[1], atol=1e-8 * np.max(np.abs(out[0])))


def test_internal_projector_is_the_package_decomposition(rng):
    """``P F`` is :func:`coop_qp.models.grasp.split_wrenches`'s internal part; ``P`` in world axes
    is the object-frame one rotated; the bounded rows drop only duplicates."""
    for n in (2, 3, 4):
        pts = rng.normal(0.0, 0.3, (n, 3))
        F = rng.normal(0.0, 10.0, (n, 6))
        P = non_squeezing_projector(pts)
        np.testing.assert_allclose(
            (P @ F.reshape(-1)).reshape(n, 6), split_wrenches(F, pts).internal, atol=1e-10
        )
        R = pin.exp3(rng.normal(size=3))
        np.testing.assert_allclose(
            rotate_projector(P, R),
            non_squeezing_projector(pts @ R.T + rng.normal(size=3)),
            atol=1e-10,
        )
        rows = independent_rows(P)
        assert rows.size == (9 if n == 2 else 6 * n)
        # Every row of P is +- a kept row: bounding the kept rows bounds them all.
        for row in P:
            assert np.min(np.minimum(np.abs(row - P[rows]), np.abs(row + P[rows])).max(1)) < 1e-9


def test_null_projector():
    """``N = I - J^T (J J^T)^-1 J``: symmetric, idempotent, ``J N = 0``; zero for n = 6."""
    rng = np.random.default_rng(1)
    J = rng.normal(size=(6, 7))
    N = null_projector(J)
    np.testing.assert_allclose(N, N.T, atol=1e-12)
    np.testing.assert_allclose(N @ N, N, atol=1e-8)
    np.testing.assert_allclose(J @ N, 0.0, atol=1e-8)
    assert np.max(np.abs(null_projector(rng.normal(size=(6, 6))))) < 1e-8


def test_joint_limit_bounds_stop_at_the_limit():
    """At the bound acceleration over the horizon the joint ends at its position limit
    (or its velocity limit, whichever is tighter)."""
    lim = JointLimits(
        torque=np.ones(2),
        velocity=np.array([2.0, 2.0]),
        position_lower=np.array([-1.0, -1.0]),
        position_upper=np.array([1.0, 1.0]),
    )
    q, qd, h = np.array([0.9, 0.0]), np.array([1.0, 0.0]), 0.1
    lo, hi = joint_limit_accelerations(q, qd, lim, h)
    assert q[0] + qd[0] * h + 0.5 * hi[0] * h * h == pytest.approx(1.0)
    assert hi[1] == pytest.approx((2.0 - 0.0) / h)  # velocity bound is tighter at rest
    assert lo[1] == pytest.approx(-2.0 / h)


def test_squeeze_equality(panda_task, rng):
    """With ``squeeze = 15 N`` the internal wrench of the solution is the projected
    inward push: 15 N along the line between the grasps."""
    ctrl = _controller(panda_task, squeeze=15.0, internal_force_max=30.0)
    tick = ctrl.tick(0.0, _moving_state(panda_task, rng, 0.1))
    sol = make_solver(Backend.QUADPROG).solve(build_problem(ctrl.layout, tick, ctrl.settings))
    assert sol.found
    d = decode(ctrl.layout, tick, sol.x)
    internal = tick.object.internal @ d.wrenches.reshape(-1)
    target = tick.object.internal @ squeeze_wrenches(tick.object.grasp_points, 15.0)
    np.testing.assert_allclose(internal, target, atol=1e-6)
    pts = tick.object.grasp_points
    inward = (pts[1] - pts[0]) / np.linalg.norm(pts[1] - pts[0])
    assert internal[:3] @ inward == pytest.approx(15.0, rel=1e-6)


def test_minimax_beats_alpha_where_alpha_exceeds_a_limit():
    """On the heavy task during the turn (a state recorded from a closed-loop run), alpha's
    torques exceed a limit; the minimax QP, for the same desired object acceleration, keeps
    the largest ratio within the limits, and its ``t`` is that ratio."""
    task = assemble(load_scenario("heavy_two_panda"), "qp_minimax")
    ctrl = task.controller
    assert isinstance(ctrl, MinimaxQPController)
    ao = AugmentedObjectController(task.team, task.trajectory, AlphaAllocator())
    dofs = task.team.dofs
    with np.load(Path(__file__).parents[1] / "data" / "qp_states.npz") as data:
        t_all, q_all, qd_all = (data[f"heavy_minimax/{k}"] for k in ("t", "q", "qd"))
        q0 = data["heavy_minimax/q0"]
    rest = TeamState(_split(q0, dofs), _split(np.zeros_like(q0), dofs))
    ctrl.reset(rest)
    ao.reset(rest)
    peaks = []
    for k in np.flatnonzero((t_all > 1.4) & (t_all < 1.8)):
        state = TeamState(_split(q_all[k], dofs), _split(qd_all[k], dofs))
        t = float(t_all[k])
        tau_alpha = ao.compute(t, state).torques
        alpha_peak = max(
            float(np.max(np.abs(tau) / a.limits.torque))
            for tau, a in zip(tau_alpha, task.arms, strict=True)
        )
        out = ctrl.compute(t, state)
        assert ctrl.last is not None and ctrl.last.level == 0
        t_var = float(ctrl.last.solution.x[ctrl.layout.t][0])
        assert out.info["qp_peak_ratio"] == pytest.approx(t_var, abs=1e-6)
        tick = ctrl.tick(t, state)
        a = decode(ctrl.layout, tick, ctrl.last.solution.x).acceleration
        np.testing.assert_allclose(a, tick.object.desired_acceleration, atol=1e-6)
        peaks.append((alpha_peak, t_var))
    peaks_arr = np.array(peaks)
    assert np.max(peaks_arr[:, 0]) > 1.1  # alpha: more than 10 % over a limit
    assert np.max(peaks_arr[:, 1]) < 1.0  # minimax: within every limit
    assert np.all(peaks_arr[:, 1] <= peaks_arr[:, 0] + 1e-9)


def _split(v: np.ndarray, dofs: list[int]) -> tuple[np.ndarray, ...]:
    return tuple(np.split(v, np.cumsum(dofs)[:-1]))


def test_task_file_parameters_are_checked():
    """A bad QP parameter in a task file names the file, the field and what is allowed."""
    import tomllib

    from coop_qp.exceptions import ScenarioError
    from coop_qp.scenario.task_file import find_task, parse_scenario

    data = tomllib.loads(find_task("heavy_two_panda").read_text())
    cases = [
        ("internal_margin", 1.5, "field 'controller': internal_margin must be in [0, 1), got 1.5"),
        ("torques", "implicit", "'controller.torques': got 'implicit'; allowed: 'eliminated'"),
        ("solver", "gurobi", "'controller.solver': got 'gurobi'; allowed: 'proxqp', 'daqp'"),
        ("solvr", "daqp", "'controller.solvr': unknown field. Did you mean 'solver'?"),
    ]
    for key, value, message in cases:
        table = {**data, "controller": {**data["controller"], key: value}}
        with pytest.raises(ScenarioError, match=re.escape(message)):
            parse_scenario(table, "heavy.toml")
