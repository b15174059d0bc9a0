"""Robot definition files: every bad field named with its file."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from coop_qp.arms.catalog import parse_definition
from coop_qp.arms.robot import Robot
from coop_qp.exceptions import RobotDefinitionError, StateError

PANDA = (Path(__file__).parents[2] / "robots" / "panda.toml").read_text()


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ("limits = 5", "field 'limits': must be a table [limits] with any of"),
        (
            "[limits]\ntorque = [1, 2, nan, 4, 5, 6, 7]",
            "field 'limits.torque': must not contain NaN, got [1, 2, nan, 4, 5, 6, 7].",
        ),
        ("[limits]\ntorque = 'x'", "field 'limits.torque': must be a list of numbers, got 'x'."),
    ],
)
def test_bad_limits(tmp_path, extra, message):
    """Non-table limits, a NaN torque limit, a non-list: refused with the file and field."""
    path = tmp_path / "p.toml"
    path.write_text(PANDA + "\n" + extra + "\n")
    with pytest.raises(RobotDefinitionError, match=f"^{path}: ") as info:
        parse_definition(path)
    assert message in str(info.value)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        (
            "panda_finger_joint1 = 0.0",
            'panda_finger_joint1 = "open"',
            "field 'locked_joints.panda_finger_joint1': must be a finite joint position [rad], got 'open'.",
        ),
        ("home = [0.0,", "home = [nan,", "field 'home': must not contain NaN"),
        (
            'end_effector = "panda_hand_tcp"',
            "end_effector = 3",
            "field 'end_effector': must be a non-empty string, got 3.",
        ),
    ],
)
def test_bad_fields(tmp_path, old, new, message):
    """A string locked joint, a NaN home, a non-string frame: named with the file and field."""
    path = tmp_path / "p.toml"
    assert old in PANDA
    path.write_text(PANDA.replace(old, new))
    with pytest.raises(RobotDefinitionError, match=f"^{path}: ") as info:
        parse_definition(path)
    assert message in str(info.value)


def test_limits_and_home_checked_against_the_urdf(tmp_path, monkeypatch):
    """lower > upper, or a home outside the limits, blames the robot file, not a task's grasp."""
    monkeypatch.setenv("COOP_QP_ROBOT_PATH", str(tmp_path))
    (tmp_path / "panda.toml").write_text(
        PANDA + "\n[limits]\nposition_lower = [1, 1, 1, 1, 1, 1, 1]\n"
        "position_upper = [0, 0, 0, 0, 0, 0, 0]\n"
    )
    with pytest.raises(RobotDefinitionError, match="field 'limits': the position limits"):
        Robot("panda")
    (tmp_path / "panda.toml").write_text(PANDA.replace("home = [0.0,", "home = [5.0,"))
    with pytest.raises(
        RobotDefinitionError, match=r"field 'home': joint\(s\) \['panda_joint1'\] lie outside"
    ):
        Robot("panda")


def test_robot_checks_its_state():
    """terms / frame_pose refuse a q of the wrong length or with NaN (StateError, a ValueError)."""
    robot = Robot("ur5")
    with pytest.raises(
        StateError, match=r"^ur5: q must be 6 finite values, got array\(\[0\., 0\.\]\)"
    ):
        robot.frame_pose([0.0, 0.0])
    with pytest.raises(ValueError, match="^ur5: qd must be 6 finite values"):
        robot.terms(np.zeros(6), np.full(6, np.nan))
    with pytest.raises(StateError, match="^ur5: q must be 6 finite numbers, got 'abc'."):
        robot.frame_pose("abc")
