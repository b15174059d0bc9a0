"""Inverse kinematics of the initial grasp configurations."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from coop_qp.arms.robot import Robot
from coop_qp.exceptions import UnreachableGraspError
from coop_qp.scenario.ik import solve_ik
from coop_qp.spatial import se3


@pytest.mark.parametrize(
    ("xyz", "yaw"), [([0.4535, 0.0901, 0.2432], 0.4486), ([0.5251, -0.0439, 0.3456], 0.4807)]
)
def test_hard_asymmetric_pair_is_reached(xyz, yaw):
    """A UR5 + Panda pair whose Panda grasp stalled at ~1e-8 is reached to 1e-6 m / 1e-5 rad,
    checked by forward kinematics, within the joint limits."""
    obj = se3(xyz, [0.0, 0.0, yaw])
    pairs = [
        (
            Robot("ur5", se3([0.0, -0.45, 0.0], [0.0, 0.0, 0.0])),
            se3([0, -0.15, 0], [-1.5708, 0, 0]),
        ),
        (Robot("panda", se3([0.0, 0.55, 0.0], [0.0, 0.0, 0.0])), se3([0, 0.15, 0], [1.5708, 0, 0])),
    ]
    for robot, grasp in pairs:
        target = obj * grasp
        q = solve_ik(robot, target, robot.home)
        miss = robot.frame_pose(q).actInv(target)
        assert np.linalg.norm(miss.translation) < 1e-6
        assert np.linalg.norm(pin.log3(miss.rotation)) < 1e-5
        assert np.all(q >= robot.limits.position_lower) and np.all(q <= robot.limits.position_upper)


def test_unreachable_grasp_says_by_how_much():
    """A target 3 m away is refused with its miss in mm, never a rounded 0.0."""
    robot = Robot("ur5")
    with pytest.raises(UnreachableGraspError) as info:
        solve_ik(robot, se3([3.0, 0.0, 0.5], [0.0, 0.0, 0.0]), restarts=1)
    assert info.value.position_error > 1.5
    assert "misses it by 0.0 mm" not in str(info.value)
    small = UnreachableGraspError("panda", 9.5e-9, 2e-6)
    assert "misses it by 9.5e-06 mm and 2e-06 rad" in str(small)
