"""Robot definitions and the Pinocchio arm at a base pose."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from coop_qp.arms.catalog import known_robots, parse_definition
from coop_qp.arms.robot import Robot
from coop_qp.arms.robot_data import resolve_urdf, robots_directory
from coop_qp.exceptions import RobotDefinitionError
from coop_qp.spatial import se3


def test_catalog_has_three_makers():
    """At least a redundant Panda, a non-redundant UR5 and an arm of a third maker."""
    robots = {n: Robot(n) for n in known_robots()}
    assert {"panda", "ur5", "xarm7"} <= set(robots)
    assert robots["panda"].is_redundant and not robots["ur5"].is_redundant
    assert len({r.definition.maker for r in robots.values()}) >= 3


def test_urdfs_come_from_example_robot_data():
    """URDFs are located in the installed example-robot-data package, not copied."""
    assert robots_directory().name == "robots"
    assert "example-robot-data" in str(robots_directory())
    assert resolve_urdf("panda_description/urdf/panda.urdf").is_file()


@pytest.mark.parametrize("name", ["panda", "ur5", "xarm7"])
def test_base_pose_is_folded_into_the_model(name, rng):
    """The hand pose of an arm at base B is B times the hand pose of the arm at the origin."""
    base = se3([0.3, -0.2, 0.1], [0.1, -0.2, 0.7])
    a, b = Robot(name), Robot(name, base)
    for _ in range(5):
        q = rng.uniform(-1, 1, a.nv)
        np.testing.assert_allclose(
            (base * a.frame_pose(q)).homogeneous, b.frame_pose(q).homogeneous, atol=1e-12
        )
        # Gravity torques change with the base orientation.
    assert not np.allclose(a.terms(q, 0 * q).g, b.terms(q, 0 * q).g)


def test_limits_from_urdf_and_panda_fingers_locked():
    """The Panda has 7 joints (fingers locked) and its URDF torque limits 87/12 N m."""
    panda = Robot("panda")
    assert panda.nv == 7 and "panda_finger_joint1" not in panda.joint_names
    np.testing.assert_array_equal(panda.limits.torque, [87, 87, 87, 87, 12, 12, 12])
    ur5 = Robot("ur5")
    np.testing.assert_array_equal(ur5.limits.torque, [150, 150, 150, 28, 28, 28])
    np.testing.assert_allclose(Robot("xarm7").damping, [10, 10, 5, 5, 5, 2, 2])


def test_terms_match_finite_differences(rng):
    """Jdot qd is the derivative of J qd along the motion, and b + g is RNEA at zero
    acceleration."""
    robot = Robot("panda", se3([0, 0, 0.1], [0, 0, 0.3]))
    q, qd = rng.uniform(-1, 1, 7), rng.normal(size=7)
    t = robot.terms(q, qd)
    h = 1e-7
    J1 = robot.frame_jacobian(pin.integrate(robot.model, q, qd * h))
    J0 = robot.frame_jacobian(pin.integrate(robot.model, q, -qd * h))
    # Classical acceleration: d/dt (J qd) with qd fixed.
    np.testing.assert_allclose(t.Jdot_qd, (J1 - J0) @ qd / (2 * h), atol=1e-5)
    np.testing.assert_allclose(
        t.b + t.g, pin.rnea(robot.model, robot.data, q, qd, np.zeros(7)), atol=1e-10
    )
    np.testing.assert_allclose(t.A, t.A.T)


def test_bad_definition_files(tmp_path):
    """A definition with an unknown field or a missing one is refused with the file name."""
    path = tmp_path / "bad.toml"
    path.write_text('urdf = "x.urdf"\nend_effector = "tool0"\nhome = [0.0]\ncolour = "red"\n')
    with pytest.raises(RobotDefinitionError, match=r"bad\.toml: unknown field\(s\) \['colour'\]"):
        parse_definition(path)
    path.write_text('urdf = "x.urdf"\nhome = [0.0]\n')
    with pytest.raises(
        RobotDefinitionError, match="bad.toml: field 'end_effector': required field is missing."
    ):
        parse_definition(path)
