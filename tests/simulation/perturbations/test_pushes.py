"""Pushes measured in MuJoCo: a push of F for T seconds changes the object's momentum by F T,
and its moment about the centre of mass is that of the force at its point."""

from __future__ import annotations

import numpy as np
import pytest

from coop_qp.arms.robot import Robot
from coop_qp.models.rigid_object import GRAVITY, RigidObject
from coop_qp.scenario.perturbations import PushSpec
from coop_qp.simulation.mujoco_scene import Scene
from coop_qp.simulation.perturbations.pushes import PushSchedule
from coop_qp.spatial import se3


@pytest.fixture(scope="module")
def free_scene() -> Scene:
    """Two Pandas and a 2 kg box with an off-centre centre of mass, the welds released (the
    object flies free: the open-loop check)."""
    arms = [
        Robot("panda", base=se3([0.0, -0.5, 0.0], [0.0, 0.0, 0.0]), name="left"),
        Robot("panda", base=se3([0.0, 0.5, 0.0], [0.0, 0.0, 0.0]), name="right"),
    ]
    obj = RigidObject.box(2.0, [0.2, 0.3, 0.15], com=[0.03, -0.02, 0.01])
    grasps = [se3([0.0, -0.15, 0.0], [-1.5708, 0.0, 0.0]), se3([0.0, 0.15, 0.0], [1.5708, 0, 0])]
    return Scene(arms, obj, se3([0.45, 0.0, 0.35], [0.0, 0.0, 0.0]), grasps)


def _momenta(scene: Scene) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linear momentum [kg m/s], angular momentum about the centre of mass [kg m^2/s] (world),
    and the centre of mass [m], from MuJoCo's state."""
    pose = scene.object_pose()
    v_o, omega = np.split(scene.object_twist(), 2)
    R = pose.rotation
    c = pose.act(scene.object.com)
    v_c = v_o + np.cross(omega, c - pose.translation)
    L = R @ scene.object.inertia @ R.T @ omega
    return scene.object.mass * v_c, L, c


def test_push_changes_momentum_by_force_times_duration(free_scene):
    """A 12 N push for 0.05 s at a corner changes the free object's momentum by (F + m g) T,
    and its angular momentum about the centre of mass by ((P - c) x F + T_p) T (to 0.1 % and
    0.5 %)."""
    scene = free_scene
    for eq in scene.weld_ids:
        scene.data.eq_active[eq] = 0
    scene.set_object_pose(se3([0.45, 0.0, 0.35], [0.0, 0.0, 0.0]))
    scene.forward()
    F, Tp, point = (
        np.array([12.0, -4.0, 3.0]),
        np.array([0.0, 0.2, 0.0]),
        np.array([0.1, 0.15, 0.0]),
    )
    push = PushSpec(at_s=0.01, duration_s=0.05, force_N=F, torque_Nm=Tp, point=point)
    schedule = PushSchedule([push], scene.model.opt.timestep)
    p0, L0, c0 = _momenta(scene)
    P0 = scene.object_pose().act(point)
    applied = 0
    for k in range(80):
        applied += schedule.apply(k, scene) is not None
        scene.step()
    p1, L1, _ = _momenta(scene)
    T = 80 * scene.model.opt.timestep
    assert applied == 50
    expected_p = F * 0.05 + scene.object.mass * GRAVITY * T
    # 0.1 %: the free joint's discrete step (velocity of the frame origin, body-axes angular
    # velocity) is not exact for the momentum of an off-centre centre of mass that rotates.
    np.testing.assert_allclose(p1 - p0, expected_p, atol=1e-3 * np.linalg.norm(expected_p))
    expected_L = (np.cross(P0 - c0, F) + Tp) * 0.05
    np.testing.assert_allclose(
        L1 - L0, expected_L, rtol=5e-3, atol=5e-3 * np.linalg.norm(expected_L)
    )
    assert np.all(scene.data.xfrc_applied[scene.object_body] == 0.0)  # off after the window
