"""Compensation of the passive joint forces a URDF declares (MuJoCo imports them).

Viscous damping ``D qd`` is cancelled exactly with the measured velocity. Dry friction
(MuJoCo ``frictionloss``, up to ``F`` per joint) is compensated feed-forward,
``F tanh(qd_ref / v0)`` with ``qd_ref`` the joint velocity the reference motion asks for:
a compensation driven by the *measured* velocity acts, for ``|qd| < v0``, as a negative
damping of slope ``F / v0`` (100 N m s/rad for the xArm7) and sets up a limit cycle that
left 2.6 mm of error on the three-arm task; the feed-forward form has no feedback path.
At rest (``qd_ref = 0``) none is applied, and the friction itself holds the joint.
"""

from __future__ import annotations

import numpy as np

from coop_qp.arms.robot import Robot

FRICTION_VELOCITY = 0.01  # [rad/s] v0


def passive_compensation(
    robot: Robot, qd: np.ndarray, qd_ref: np.ndarray | None = None, friction: bool = True
) -> np.ndarray:
    """Torques [N m] that cancel the arm's joint damping (and, given ``qd_ref``, dry friction)."""
    tau = robot.damping * qd
    if friction and qd_ref is not None and np.any(robot.friction):
        tau = tau + robot.friction * np.tanh(qd_ref / FRICTION_VELOCITY)
    return tau


def reference_joint_velocity(J: np.ndarray, twist: np.ndarray) -> np.ndarray:
    """Joint velocity [rad/s] giving ``twist`` at the point of Jacobian ``J`` (least norm)."""
    return np.linalg.lstsq(J, twist, rcond=None)[0]
