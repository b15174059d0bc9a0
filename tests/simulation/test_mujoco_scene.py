"""The MuJoCo scene built from the same URDFs agrees with Pinocchio, and its weld wrenches
balance the object's weight."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from coop_qp.arms.catalog import known_robots
from coop_qp.arms.robot import Robot
from coop_qp.models.rigid_object import RigidObject
from coop_qp.simulation.mujoco_scene import Scene
from coop_qp.spatial import se3


@pytest.fixture(scope="module")
def mixed_scene() -> Scene:
    """Every robot in robots/ once, at tilted base poses, holding one box."""
    arms = [
        Robot(
            name,
            se3([0.9 * k, 0.4 * (-1) ** k, 0.05 * k], [0.1 * k, -0.05, 0.7 * k]),
            f"{name}_{k}",
        )
        for k, name in enumerate(known_robots())
    ]
    obj = RigidObject.box(2.0, [0.3, 0.2, 0.1], com=[0.03, -0.01, 0.02])
    return Scene(
        arms, obj, se3([0.5, 0, 0.4], [0.1, 0.2, 0.3]), [se3([0, 0, 0], [0, 0, 0])] * len(arms)
    )


def test_every_robot_is_in_the_scene(mixed_scene):
    """The mixed scene holds one arm per robot definition, with one actuator per joint."""
    assert [a.definition.name for a in mixed_scene.arms] == known_robots()
    assert mixed_scene.model.nu == sum(a.nv for a in mixed_scene.arms)


@pytest.mark.parametrize("seed", range(5))
def test_pinocchio_and_mujoco_agree(mixed_scene, seed):
    """Mass matrix, bias forces, gravity, hand pose and hand Jacobian agree to <= 1e-9 for
    every robot at seeded random states."""
    scene = mixed_scene
    m, d = scene.model, scene.data
    rng = np.random.default_rng(seed)
    states = []
    for i, robot in enumerate(scene.arms):
        lo = np.maximum(robot.limits.position_lower, -np.pi)
        hi = np.minimum(robot.limits.position_upper, np.pi)
        q, qd = rng.uniform(lo, hi), rng.normal(0, 1.0, robot.nv)
        scene.set_arm_state(i, q, qd)
        states.append((q, qd))
    gravity = [_mujoco_gravity(scene, i, q) for i, (q, _) in enumerate(states)]
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    for i, (robot, (q, qd)) in enumerate(zip(scene.arms, states, strict=True)):
        dofs = scene.arm_dofs[i]
        terms = robot.terms(q, qd)
        np.testing.assert_allclose(M[np.ix_(dofs, dofs)], terms.A, atol=1e-9)
        np.testing.assert_allclose(d.qfrc_bias[dofs], terms.b + terms.g, atol=1e-9)
        np.testing.assert_allclose(gravity[i], terms.g, atol=1e-9)
        body = m.body(scene.prefixes[i] + scene._hand_body_name(robot)).id
        off = scene._hand_offset(robot)
        pose = pin.SE3(d.xmat[body].reshape(3, 3), d.xpos[body].copy()) * off
        np.testing.assert_allclose(pose.homogeneous, terms.pose.homogeneous, atol=1e-9)
        jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        mujoco.mj_jac(m, d, jp, jr, pose.translation, body)
        np.testing.assert_allclose(np.vstack([jp, jr])[:, dofs], terms.J, atol=1e-9)


def _mujoco_gravity(scene: Scene, i: int, q: np.ndarray) -> np.ndarray:
    """MuJoCo's gravity torques of arm i: its bias forces at zero velocity."""
    d2 = mujoco.MjData(scene.model)
    d2.qpos[:] = scene.data.qpos
    d2.qvel[:] = 0.0
    d2.qpos[scene.arm_qpos[i]] = q
    mujoco.mj_forward(scene.model, d2)
    return d2.qfrc_bias[scene.arm_dofs[i]].copy()


@pytest.mark.parametrize("com", [(0.0, 0.0, 0.0), (0.04, -0.03, 0.02)])
def test_static_weld_wrenches_sum_to_the_weight(panda_task, com):
    """Held still by the controller until settled, the weld wrenches on the object sum to
    its weight, with the moment of an off-centre centre of mass."""
    task = panda_task
    obj = RigidObject.box(3.0, task.scenario.object.size, com=com)
    pose = task.scenario.object_pose.se3()
    scene = Scene(task.arms, obj, pose, task.team.grasps, timestep=task.scenario.dt)
    from coop_qp.allocators import NonSqueezingAllocator
    from coop_qp.controllers.augmented_object import AugmentedObjectController
    from coop_qp.models.team import Team
    from coop_qp.models.trajectory import Hold
    from coop_qp.simulation.runner import LoopSettings, run_closed_loop

    team = Team(task.arms, obj, task.team.grasps)
    ctrl = AugmentedObjectController(team, Hold(pose), NonSqueezingAllocator())
    log = run_closed_loop(scene, ctrl, task.q0, LoopSettings(duration=0.5))
    assert log.status == "ok"
    # Settled: the object is at rest and the welds carry exactly its weight.
    assert np.abs(scene.data.qvel[scene.object_dofs]).max() < 1e-6
    wrenches = scene.grasp_wrenches(at="object")
    total = wrenches.sum(axis=0)
    weight = np.array([0.0, 0.0, 9.81 * obj.mass])
    pose = scene.object_pose()
    c = pose.rotation @ np.asarray(com, dtype=float)
    np.testing.assert_allclose(total[:3], weight, atol=1e-6 * 9.81 * obj.mass)
    np.testing.assert_allclose(total[3:], np.cross(c, weight), atol=1e-6)
    # Moments about the grasp points are consistent with those about the object origin.
    at_grasp = scene.grasp_wrenches()
    pts = scene.grasp_points()
    for k in range(len(task.arms)):
        shifted = wrenches[k, 3:] + np.cross(pose.translation - pts[k], wrenches[k, :3])
        np.testing.assert_allclose(at_grasp[k, 3:], shifted, atol=1e-9)
