"""Khatib's augmented object (Lemma 2, eqs. 21-25, 44-45, 52-55) against Pinocchio's
constrained dynamics of the whole team, and against MuJoCo."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from constrained import build_team_model, consistent_velocities, object_acceleration

from coop_qp.api import make_scene
from coop_qp.arms.operational import effector_terms
from coop_qp.arms.robot import Robot
from coop_qp.exceptions import SingularConfigurationError
from coop_qp.models.augmented_object import (
    augmented_object,
    null_space_projector,
    reflected_load_inverse,
)
from coop_qp.models.rigid_object import object_terms
from coop_qp.models.team import TeamState
from coop_qp.spatial import se3

TASKS = ["panda_task", "ur5_task", "three_arm_task"]


def _moving_state(task, rng, twist_scale=0.3):
    """A state where every arm moves consistently with one random object twist."""
    pose = task.scenario.object_pose.se3()
    twist = rng.normal(0.0, twist_scale, 6)
    hands = [pose * g for g in task.team.grasps]
    hand_twists = []
    for h in hands:
        r = h.translation - pose.translation
        ht = twist.copy()
        ht[:3] += np.cross(twist[3:], r)
        hand_twists.append(ht)
    qd = consistent_velocities(task.arms, task.q0, hand_twists, rng)
    return pose, twist, TeamState(tuple(task.q0), tuple(qd))


def _terms(task, state, point):
    team = task.team
    hands = team.hand_terms(state)
    obj = team.object_state(hands[0])
    effs = team.effectors_at(hands, point)
    load = object_terms(team.object.inertial, obj.pose, obj.twist[3:], point)
    return obj, effs, load, augmented_object(load, effs)


@pytest.mark.parametrize("task_name", TASKS)
@pytest.mark.parametrize("point_kind", ["com", "corner"])
def test_lemma2_matches_pinocchio_constrained_dynamics(request, rng, task_name, point_kind):
    """Lambda_s^-1 (sum Jbar_i^T Gamma_i - mu_s - p_s) is the object acceleration that
    Pinocchio's constrained dynamics gives for the same torques (<= 1e-6 relative)."""
    task = request.getfixturevalue(task_name)
    tm = build_team_model(task.arms, task.scenario.object, task.team.grasps)
    point = task.team.object.com if point_kind == "com" else task.team.object.size / 2
    for _ in range(3):
        pose, twist, state = _moving_state(task, rng)
        obj, effs, load, aug = _terms(task, state, point)
        torques = [rng.uniform(-0.3, 0.3) * a.limits.torque for a in task.arms]
        lemma = np.linalg.solve(
            aug.Lambda, sum(e.Jbar.T @ t for e, t in zip(effs, torques)) - aug.mu - aug.p
        )
        reference = object_acceleration(
            tm, obj.pose, obj.twist, list(state.q), list(state.qd), torques, point
        )
        assert np.linalg.norm(lemma - reference) <= 1e-6 * np.linalg.norm(reference)


@pytest.mark.parametrize("task_name", TASKS)
def test_lemma2_matches_mujoco(request, rng, task_name):
    """MuJoCo with stiff weld equality constraints gives the Lemma-2 object acceleration
    (to the softness of its welds: <= 2 % relative). Joint damping is cancelled and dry
    friction switched off: they are not part of Lemma 2."""
    task = request.getfixturevalue(task_name)
    scene = make_scene(task)
    scene.model.dof_frictionloss[:] = 0.0
    point = task.team.object.com
    pose, twist, state = _moving_state(task, rng, twist_scale=0.1)
    obj, effs, load, aug = _terms(task, state, point)
    torques = [rng.uniform(-0.2, 0.2) * a.limits.torque for a in task.arms]
    applied = [t + a.damping * qd for t, a, qd in zip(torques, task.arms, state.qd)]
    for i in range(len(task.arms)):
        scene.set_arm_state(i, state.q[i], state.qd[i])
    scene.set_object_pose(obj.pose, obj.twist)
    scene.set_torques(applied)
    mujoco.mj_forward(scene.model, scene.data)
    acc = scene.data.qacc[scene.object_dofs]
    R = obj.pose.rotation
    v, w = obj.twist[:3], obj.twist[3:]
    # MuJoCo: d/dt of (world velocity of the body origin, body-axes omega).
    dw = R @ acc[3:]
    rc = R @ point
    a_com = acc[:3] + np.cross(dw, rc) + np.cross(w, np.cross(w, rc))
    mj = np.concatenate([a_com, dw])
    lemma = np.linalg.solve(
        aug.Lambda, sum(e.Jbar.T @ t for e, t in zip(effs, torques)) - aug.mu - aug.p
    )
    assert np.linalg.norm(lemma - mj) <= 0.02 * np.linalg.norm(mj)
    del v


def test_object_terms_match_pinocchio_rnea(rng):
    """The object's Lambda a + mu + p at an arbitrary point equals Pinocchio's inverse
    dynamics of a free-flying body with the same inertia."""
    from coop_qp.models.rigid_object import InertialParameters

    inertial = InertialParameters(2.5, np.array([0.03, -0.02, 0.01]), np.diag([0.02, 0.03, 0.04]))
    model = pin.Model()
    jid = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "body")
    model.appendBodyToJoint(
        jid, pin.Inertia(inertial.mass, inertial.com, inertial.inertia), pin.SE3.Identity()
    )
    data = model.createData()
    for _ in range(5):
        pose = pin.SE3.Random()
        point = rng.normal(0, 0.1, 3)
        v_loc, w_loc = rng.normal(size=3), rng.normal(size=3)
        a_loc, dw_loc = rng.normal(size=3), rng.normal(size=3)
        quat = pin.Quaternion(pose.rotation)
        q = np.concatenate([pose.translation, [quat.x, quat.y, quat.z, quat.w]])
        f_loc = pin.rnea(model, data, q, np.r_[v_loc, w_loc], np.r_[a_loc, dw_loc])  # about origin
        R = pose.rotation
        # Classical acceleration of the point, world axes.
        a_origin = a_loc + np.cross(w_loc, v_loc)
        a_point = R @ (a_origin + np.cross(dw_loc, point) + np.cross(w_loc, np.cross(w_loc, point)))
        terms = object_terms(inertial, pose, R @ w_loc, point)
        wrench = terms.Lambda @ np.r_[a_point, R @ dw_loc] + terms.mu + terms.p
        # Pinocchio's wrench about the origin, local axes -> about the point, world axes.
        f, m = R @ f_loc[:3], R @ f_loc[3:]
        m_point = m - np.cross(R @ point, f)
        np.testing.assert_allclose(wrench, np.r_[f, m_point], atol=1e-10)


def test_reflected_load_inverse_equals_dynamically_consistent_inverse(panda_task, rng):
    """Eq. (53)'s Jbar with A_plus = A + J^T (Lambda_s - Lambda_i) J equals A^-1 J^T Lambda_i
    (Woodbury identity), so the controller may use the cheaper one."""
    _, _, state = _moving_state(panda_task, rng)
    _, effs, _, aug = _terms(panda_task, state, panda_task.team.object.com)
    for e in effs:
        np.testing.assert_allclose(reflected_load_inverse(e, aug.Lambda), e.Jbar, atol=1e-9)


@pytest.mark.parametrize("task_name", ["panda_task", "three_arm_task"])
def test_null_space_torques_do_not_move_the_object(request, rng, task_name):
    """Torques through (I - J^T Jbar^T) (eq. 54) leave the object acceleration unchanged,
    in Pinocchio's constrained dynamics and in MuJoCo."""
    task = request.getfixturevalue(task_name)
    tm = build_team_model(task.arms, task.scenario.object, task.team.grasps)
    pose, twist, state = _moving_state(task, rng, twist_scale=0.0)
    obj, effs, load, aug = _terms(task, state, task.team.object.com)
    point = task.team.object.com
    base = [e.arm.g.copy() for e in effs]
    null = []
    for robot, e in zip(task.arms, effs):
        extra = np.zeros(robot.nv)
        if robot.is_redundant:
            Jbar = reflected_load_inverse(e, aug.Lambda)
            extra = null_space_projector(e, Jbar) @ rng.uniform(-3, 3, robot.nv)
        null.append(extra)
    assert any(np.linalg.norm(x) > 0.5 for x in null)
    a0 = object_acceleration(tm, obj.pose, obj.twist, list(state.q), list(state.qd), base, point)
    a1 = object_acceleration(
        tm,
        obj.pose,
        obj.twist,
        list(state.q),
        list(state.qd),
        [b + n for b, n in zip(base, null)],
        point,
    )
    np.testing.assert_allclose(a1, a0, atol=1e-8)

    scene = make_scene(task)
    scene.model.dof_frictionloss[:] = 0.0
    accs = []
    for torques in (base, [b + n for b, n in zip(base, null)]):
        for i in range(len(task.arms)):
            scene.set_arm_state(i, state.q[i], state.qd[i])
        scene.set_object_pose(obj.pose)
        scene.set_torques(torques)
        mujoco.mj_forward(scene.model, scene.data)
        accs.append(scene.data.qacc[scene.object_dofs].copy())
    assert np.linalg.norm(accs[1] - accs[0]) <= 1e-3 * (1 + np.linalg.norm(accs[0]))


def test_singular_arm_is_reported_not_nan():
    """A stretched-out UR5 (wrist singularity) raises SingularConfigurationError naming the
    robot, instead of returning NaN torques."""
    robot = Robot("ur5", se3([0, 0, 0], [0, 0, 0]))
    q = np.zeros(robot.nv)  # fully stretched: aligned wrist axes
    terms = robot.terms(q, np.zeros(robot.nv))
    with pytest.raises(
        SingularConfigurationError, match=r"robot 'ur5' is singular \(condition number"
    ):
        effector_terms(terms, robot.name)
