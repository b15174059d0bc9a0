"""Compensation of the passive joint forces a URDF declares (MuJoCo imports them).

Viscous damping ``D qd`` is cancelled exactly. Dry friction (MuJoCo ``frictionloss``) is
cancelled with a smooth sign, ``F tanh(qd / v0)``: exact above a few ``v0``, and it fades
out at rest, where the friction needs no compensation to hold.
"""

from __future__ import annotations

import numpy as np

from coop_qp.robot import Robot

FRICTION_VELOCITY = 0.01  # [rad/s] v0


def passive_compensation(robot: Robot, qd: np.ndarray, friction: bool = True) -> np.ndarray:
    """Torques [N m] that cancel the arm's joint damping (and dry friction)."""
    tau = robot.damping * qd
    if friction and np.any(robot.friction):
        tau = tau + robot.friction * np.tanh(qd / FRICTION_VELOCITY)
    return tau
