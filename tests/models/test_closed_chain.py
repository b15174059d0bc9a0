"""Closed-chain dynamics in arm 1's coordinates (section 3) against MuJoCo."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from constrained import build_team_model, consistent_velocities, object_acceleration

from coop_qp.api import make_scene
from coop_qp.arms.operational import effector_terms
from coop_qp.models.closed_chain import OperationalInertiaRate, closed_chain_terms
from coop_qp.scenario.assembly import Assembly
from coop_qp.scenario.ik import solve_ik
from coop_qp.spatial import cross

TASKS = ["panda_task", "ur5_task"]


def _random_state(
    asm: Assembly, rng: np.random.Generator
) -> tuple[pin.SE3, np.ndarray, list, list]:
    """A consistent closed-chain state near the task's start: object pose and twist, q, qd."""
    nominal = asm.scenario.object_pose.se3()
    pose = pin.SE3(
        pin.exp3(rng.normal(0.0, 0.15, 3)) @ nominal.rotation,
        nominal.translation + rng.normal(0.0, 0.03, 3),
    )
    twist = np.r_[rng.normal(0.0, 0.2, 3), rng.normal(0.0, 0.6, 3)]  # origin velocity; omega
    q, hand_twists = [], []
    for i, robot in enumerate(asm.team.arms):
        target = asm.team.hand_target(i, pose)
        q.append(solve_ik(robot, target, asm.q0[i]))
        r = target.translation - pose.translation
        hand_twists.append(np.r_[twist[:3] + cross(twist[3:], r), twist[3:]])
    qd = consistent_velocities(asm.team.arms, q, hand_twists, rng)
    return pose, twist, q, qd


def _mujoco_accelerations(
    asm: Assembly, pose: pin.SE3, twist: np.ndarray, q: list, qd: list, torques: list
) -> tuple[list[np.ndarray], float]:
    """Joint accelerations in MuJoCo, and the largest weld slip acceleration [m/s^2, rad/s^2]."""
    scene = make_scene(asm)
    for i in range(len(q)):
        scene.set_arm_state(i, q[i], qd[i])
    scene.set_object_pose(pose, twist)
    # MuJoCo applies the URDF damping: cancel it, so that the torques are J^T u only.
    scene.set_torques(
        [t + a.damping * v for t, a, v in zip(torques, asm.team.arms, qd, strict=True)]
    )
    scene.forward()
    assert scene.weld_violation() < 1e-8
    # Soft welds: each constraint row accelerates by -R f (MuJoCo's regulariser R).
    d = scene.data
    slip = float(np.max(np.abs(d.efc_R[: d.nefc] * d.efc_force[: d.nefc])))
    return [d.qacc[dofs].copy() for dofs in scene.arm_dofs], slip


def _case(asm: Assembly, rng: np.random.Generator) -> tuple:
    """A random consistent state, the hands' terms and wrenches u_i, and torques J_i^T u_i."""
    pose, twist, q, qd = _random_state(asm, rng)
    hands = [
        effector_terms(a.terms(qi, vi)) for a, qi, vi in zip(asm.team.arms, q, qd, strict=True)
    ]
    wrenches = [h.p + np.r_[rng.normal(0.0, 3.0, 3), rng.normal(0.0, 0.2, 3)] for h in hands]
    torques = [h.arm.J.T @ u for h, u in zip(hands, wrenches, strict=True)]
    for tau, robot in zip(torques, asm.team.arms, strict=True):
        assert np.all(np.abs(tau) < 0.9 * robot.limits.torque)  # MuJoCo would clamp
    return pose, twist, q, qd, hands, wrenches, torques


@pytest.mark.parametrize("task", TASKS)
def test_closed_chain_matches_rigid_constrained_dynamics(
    task: str, request: pytest.FixtureRequest, rng: np.random.Generator
) -> None:
    """H^-1 (sum T_i^T u_i - n) is hand 1's acceleration in Pinocchio's rigid KKT dynamics."""
    asm = request.getfixturevalue(task)
    team = asm.team
    truth = asm.scenario.object
    tm = build_team_model(team.arms, truth, team.grasps)
    for _ in range(3):
        pose, twist, q, qd, hands, wrenches, torques = _case(asm, rng)
        cc = closed_chain_terms(hands, truth.inertial, pose)
        expected = object_acceleration(tm, pose, twist, q, qd, torques, team.grasps[0].translation)
        np.testing.assert_allclose(cc.acceleration(wrenches), expected, atol=1e-7)
        np.testing.assert_allclose(cc.H, cc.H.T, atol=1e-9)
        assert np.linalg.eigvalsh(cc.H)[0] > 0
        np.testing.assert_allclose(cc.T[1] @ hands[0].arm.twist, hands[1].arm.twist, atol=1e-9)
        # T_2 is not constant (erratum to sec. 3): without Tdot_i nu_1 the prediction is off.
        n_const_T = cc.n - sum(
            T.T @ h.Lambda @ Td for T, h, Td in zip(cc.T, hands, cc.Tdot_nu, strict=True)
        )
        a_const_T = np.linalg.solve(cc.H, cc.generalized_force(wrenches) - n_const_T)
        assert np.abs(a_const_T - expected).max() > 1e-4


@pytest.mark.parametrize("task", TASKS)
def test_closed_chain_matches_mujoco(
    task: str, request: pytest.FixtureRequest, rng: np.random.Generator
) -> None:
    """H a_1 + n = sum T_i^T u_i with a_1 from MuJoCo's qacc (to MuJoCo's weld compliance)."""
    asm = request.getfixturevalue(task)
    truth = asm.scenario.object.inertial
    for _ in range(3):
        pose, twist, q, qd, hands, wrenches, torques = _case(asm, rng)
        qdd, slip = _mujoco_accelerations(asm, pose, twist, q, qd, torques)
        acc = [h.arm.J @ a + h.arm.Jdot_qd for h, a in zip(hands, qdd, strict=True)]
        cc = closed_chain_terms(hands, truth, pose)
        # MuJoCo's welds are soft (regularised by 1e-4 of a diagonal estimate of the
        # constraint inertia): the hands slip on the object by up to a few times R f.
        assert slip < 0.05 * np.abs(acc[0]).max()
        tol = 3 * slip + 1e-3 * np.abs(acc[0]).max()
        np.testing.assert_allclose(cc.acceleration(wrenches), acc[0], atol=tol)
        v = cc.generalized_force(wrenches)
        np.testing.assert_allclose(cc.H @ acc[0] + cc.n, v, atol=tol * np.abs(cc.H).max())
        # The rigid grasp: hand 2 moves as T_2 a_1 + Tdot_2 nu_1 (both hands slip: 2 x tol).
        np.testing.assert_allclose(cc.T[1] @ acc[0] + cc.Tdot_nu[1], acc[1], atol=2 * tol)


@pytest.mark.parametrize("task", TASKS)
def test_operational_inertia_rate_matches_finite_differences(
    task: str, request: pytest.FixtureRequest, rng: np.random.Generator
) -> None:
    """The analytic dLambda/dt equals the central difference of Lambda(q + t qd)."""
    asm = request.getfixturevalue(task)
    robot = asm.team.arms[0]
    rate = OperationalInertiaRate(robot.model, robot.ee_frame)
    for _ in range(3):
        q = asm.q0[0] + rng.normal(0.0, 0.2, robot.nv)
        qd = rng.normal(0.0, 1.0, robot.nv)
        analytic = rate(q, qd, effector_terms(robot.terms(q, qd)))
        h = 1e-6
        L_plus = effector_terms(robot.terms(q + h * qd, qd)).Lambda
        L_minus = effector_terms(robot.terms(q - h * qd, qd)).Lambda
        numeric = (L_plus - L_minus) / (2 * h)
        np.testing.assert_allclose(analytic, numeric, atol=1e-5 * (np.abs(numeric).max() + 1))
