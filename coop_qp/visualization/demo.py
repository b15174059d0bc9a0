"""A synthetic run to try the viewer without a controller: two Pandas lifting a box.

The arms follow the object by inverse kinematics, and the recorded forces are made up from
statics: each hand carries half the weight, plus an internal squeeze along the line of the
grasps; the torques are ``g(q) + J^T w``. It is a picture of a plausible run, not the
output of any controller in this package (its ``controller`` field says "synthetic").
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from coop_qp.arms.robot import Robot
from coop_qp.simulation.log import ArmRecord, RunLog
from coop_qp.spatial import se3

_G = 9.81  # [m/s^2]


def _ik(robot: Robot, target: pin.SE3, q: np.ndarray, iterations: int) -> np.ndarray:
    """Damped least squares on the hand frame, from ``q`` [rad]."""
    for _ in range(iterations):
        pose = robot.frame_pose(q)
        err = pin.log6(pose.actInv(target)).vector  # local frame error [m, rad]
        if np.linalg.norm(err) < 1e-9:
            break
        J = pin.computeFrameJacobian(robot.model, robot.data, q, robot.ee_frame, pin.LOCAL)
        dq = J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(6), err)
        q = np.clip(q + dq, robot.limits.position_lower, robot.limits.position_upper)
    return q


def demo_log(
    duration: float = 2.0,
    dt: float = 1e-3,
    object_size: tuple[float, float, float] = (0.3, 0.3, 0.3),
    mass: float = 2.0,
) -> RunLog:
    """Two Pandas at y = -0.45 and +0.45 m holding a box in front of them, lifting and swaying.

    Args:
        duration: run length [s]; dt: sample period [s].
        object_size: box edges [m]; mass: box mass [kg].
    """
    if not (duration >= 0 and dt > 0):
        raise ValueError(f"need duration >= 0 and dt > 0 [s], got {duration!r}, {dt!r}.")
    size = np.asarray(object_size, dtype=float)
    half_y = 0.5 * size[1]
    arms = [
        Robot("panda", se3([0.0, -0.45, 0.0], [0.0, 0.0, 0.0]), name="left"),
        Robot("panda", se3([0.0, 0.45, 0.0], [0.0, 0.0, 0.0]), name="right"),
    ]
    # Hand frames in the object frame: on the -y and +y faces, approach (z) into the box,
    # fingers' closing axis (y) vertical.
    grasps = [
        se3([0.0, -half_y, 0.0], [-np.pi / 2, 0.0, 0.0]) * se3([0, 0, 0], [0, 0, np.pi / 2]),
        se3([0.0, half_y, 0.0], [np.pi / 2, 0.0, 0.0]) * se3([0, 0, 0], [0, 0, -np.pi / 2]),
    ]
    t = np.arange(0.0, duration + 0.5 * dt, dt)
    T = t.size
    p0 = np.array([0.5, 0.0, 0.35])
    s = np.sin(np.pi * np.clip(t / max(duration, 1e-9), 0.0, 1.0))
    desired = np.zeros((T, 4, 4))
    desired[:] = np.eye(4)
    desired[:, 0, 3] = p0[0] + 0.04 * s
    desired[:, 1, 3] = p0[1] + 0.06 * np.sin(2 * np.pi * t / max(duration, 1e-9))
    desired[:, 2, 3] = p0[2] + 0.08 * s

    qs = [np.zeros((T, r.nv)) for r in arms]
    taus = [np.zeros((T, r.nv)) for r in arms]
    q = [r.home for r in arms]
    object_pose = np.zeros((T, 4, 4))
    wrenches = np.zeros((T, 2, 6))
    internal = np.zeros((T, 2, 6))
    weight = mass * _G
    for k in range(T):
        target = pin.SE3(desired[k])
        for i, (robot, grasp) in enumerate(zip(arms, grasps, strict=True)):
            q[i] = _ik(robot, target * grasp, q[i], 40 if k == 0 else 3)
            qs[i][k] = q[i]
        # The measured object is where arm 0's hand holds it.
        measured = arms[0].frame_pose(q[0]) * grasps[0].inverse()
        object_pose[k] = measured.homogeneous
        squeeze = 15.0 + 8.0 * s[k]  # [N]
        for i, grasp in enumerate(grasps):
            point = (measured * grasp).translation
            inward = measured.translation - point
            inward /= np.linalg.norm(inward)
            internal[k, i, :3] = squeeze * inward
            wrenches[k, i, :3] = internal[k, i, :3] + np.array([0.0, 0.0, 0.5 * weight])
        for i, robot in enumerate(arms):
            terms = robot.terms(q[i], np.zeros(robot.nv))
            taus[i][k] = terms.g + terms.J.T @ wrenches[k, i]
    return RunLog(
        task="demo_two_panda_box",
        controller="synthetic",
        allocator="synthetic",
        arms=[
            ArmRecord(
                r.name, r.definition.name, r.base.homogeneous, g.homogeneous, r.limits.torque.copy()
            )
            for r, g in zip(arms, grasps, strict=True)
        ],
        object_size=size,
        object_mass=float(mass),
        object_com=np.zeros(3),
        t=t,
        q=qs,
        qd=[np.gradient(x, dt, axis=0) if T > 1 else np.zeros_like(x) for x in qs],
        tau=taus,
        object_pose=object_pose,
        desired_pose=desired,
        grasp_wrenches=wrenches,
        internal_wrenches=internal,
        tick_time=np.zeros(T),
        status="ok",
    )
