"""Compensation of the passive joint forces a URDF declares (MuJoCo imports them).

Viscous damping ``D qd`` is cancelled exactly with the measured velocity. Dry friction
(MuJoCo ``frictionloss``, up to ``F`` per joint) is compensated feed-forward,
``F tanh(qd_ref / v0)`` with ``qd_ref`` the joint velocity the reference motion asks for:
a compensation driven by the *measured* velocity acts, for ``|qd| < v0``, as a negative
damping of slope ``F / v0`` (100 N m s/rad for the xArm7) and sets up a limit cycle that
left 2.6 mm of error on the three-arm task; the feed-forward form has no feedback path.
At rest (``qd_ref = 0``) none is applied, and the friction itself holds the joint.

The compensation is written once, as the block :func:`passive_torques`, which the
controllers' readable code and compiled ticks both call.
"""

from __future__ import annotations

import numpy as np

from coop_qp.arms.robot import Robot
from coop_qp.kernels import jit
from coop_qp.kernels.linalg import cho_solve, chol, mm, mv

FRICTION_VELOCITY = 0.01  # [rad/s] v0


@jit
def friction_feedforward(friction: np.ndarray, qd_ref: np.ndarray) -> np.ndarray:
    """``F tanh(qd_ref / v0)`` [N m]: dry friction ``friction`` (n,) [N m] compensated
    feed-forward at the reference joint velocity ``qd_ref`` (n,) [rad/s]."""
    return friction * np.tanh(qd_ref / FRICTION_VELOCITY)


@jit
def passive_torques(
    J: np.ndarray,
    qd: np.ndarray,
    damping: np.ndarray,
    friction: np.ndarray,
    twist: np.ndarray,
    friction_on: bool,
    tau: np.ndarray,
) -> bool:
    """``tau += D qd`` (n,) [N m] and, with ``friction_on`` and a joint with dry friction,
    ``tau += F tanh(qd_ref / v0)`` with ``qd_ref = J^T (J J^T)^-1 twist`` the least-norm joint
    velocity giving ``twist`` (6,) at the point of Jacobian ``J`` (6, n); False (and only the
    damping added) if ``J J^T`` is singular."""
    tau += damping * qd
    if not (friction_on and np.any(friction != 0.0)):
        return True
    L = np.zeros((6, 6))
    if not chol(mm(J, J.T), 6, L):
        return False
    y = np.zeros((6, 1))
    y[:, 0] = twist
    cho_solve(L, 6, y)
    tau += friction_feedforward(friction, mv(J.T, y[:, 0]))
    return True


def passive_compensation(
    robot: Robot, qd: np.ndarray, qd_ref: np.ndarray | None = None, friction: bool = True
) -> np.ndarray:
    """Torques [N m] that cancel the arm's joint damping (and, given ``qd_ref``, dry friction)."""
    tau = robot.damping * qd
    if friction and qd_ref is not None and np.any(robot.friction):
        tau = tau + friction_feedforward(robot.friction, np.asarray(qd_ref, dtype=float))
    return tau


def reference_joint_velocity(J: np.ndarray, twist: np.ndarray) -> np.ndarray:
    """Joint velocity [rad/s] giving ``twist`` at the point of Jacobian ``J`` (least norm)."""
    return np.linalg.lstsq(J, twist, rcond=None)[0]
