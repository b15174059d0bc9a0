"""Inverse kinematics of one arm's hand frame, for the initial configuration of a task."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from coop_qp.arms.robot import Robot
from coop_qp.exceptions import UnreachableGraspError


def solve_ik(
    robot: Robot,
    target: pin.SE3,
    seed: npt.ArrayLike | None = None,
    tolerance: float = 1e-10,
    max_iterations: int = 300,
    restarts: int = 8,
    margin: float = 0.05,
) -> np.ndarray:
    """Joint positions [rad] that put the hand frame at ``target``.

    Damped least squares on ``log6`` of the hand error, within the joint limits shrunk by
    ``margin`` [rad], with a null-space pull to the seed for redundant arms. Restarts from
    perturbed seeds (fixed random seed, so results are reproducible).

    Raises:
        UnreachableGraspError: no solution within the limits; says by how much it misses.
    """
    lo = robot.limits.position_lower + margin
    hi = robot.limits.position_upper - margin
    seed = robot.home if seed is None else np.asarray(seed, dtype=float)
    rng = np.random.default_rng(0)
    best_q, best_err = seed.copy(), np.full(6, np.inf)
    for attempt in range(restarts + 1):
        q = np.clip(seed if attempt == 0 else seed + rng.normal(0.0, 0.5, robot.nv), lo, hi)
        q0 = q.copy()
        for _ in range(max_iterations):
            current = robot.frame_pose(q)
            err = pin.log6(current.actInv(target)).vector  # in the hand frame
            if np.linalg.norm(err) < tolerance:
                break
            J = pin.computeFrameJacobian(robot.model, robot.data, q, robot.ee_frame, pin.LOCAL)
            # Pinocchio's IK convention: d/dq log6(current^-1 target) = -Jlog6(...) J.
            J = pin.Jlog6(current.actInv(target).inverse()) @ J
            damping = 1e-8 + 1e-3 * min(1.0, float(err @ err))
            JJt = J @ J.T + damping * np.eye(6)
            dq = J.T @ np.linalg.solve(JJt, err)
            step = np.linalg.norm(dq)
            if step > 0.5:
                dq *= 0.5 / step
            if robot.is_redundant:
                N = np.eye(robot.nv) - J.T @ np.linalg.solve(JJt, J)
                dq += N @ (0.1 * (q0 - q))
            q = np.clip(q + dq, lo, hi)
        err = pin.log6(robot.frame_pose(q).actInv(target)).vector
        if np.linalg.norm(err) < np.linalg.norm(best_err):
            best_q, best_err = q.copy(), err
        if np.linalg.norm(err) < 1e-8:
            return q
    residual = robot.frame_pose(best_q).actInv(target)
    raise UnreachableGraspError(
        robot.name,
        float(np.linalg.norm(residual.translation)),
        float(np.linalg.norm(pin.log3(residual.rotation))),
    )
