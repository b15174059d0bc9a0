"""Inverse kinematics of one arm's hand frame, for the initial configuration of a task."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from coop_qp.arms.robot import Robot
from coop_qp.exceptions import UnreachableGraspError

POSITION_TOLERANCE = 1e-6  # [m] a grasp is reached when the hand is this close ...
ORIENTATION_TOLERANCE = 1e-5  # [rad] ... and this well aligned


def _error(robot: Robot, q: np.ndarray, target: pin.SE3) -> tuple[np.ndarray, pin.SE3]:
    """``log6`` of the hand error in the hand frame, and the error placement."""
    residual = robot.frame_pose(q).actInv(target)
    return pin.log6(residual).vector, residual


def _step(
    robot: Robot, q: np.ndarray, target: pin.SE3, damping: float
) -> tuple[np.ndarray, np.ndarray]:
    """Damped Gauss-Newton step on ``log6(current^-1 target)``: (dq [rad], its Jacobian)."""
    err, residual = _error(robot, q, target)
    J = pin.computeFrameJacobian(robot.model, robot.data, q, robot.ee_frame, pin.LOCAL)
    # Pinocchio's IK convention: d/dq log6(current^-1 target) = -Jlog6(...) J.
    J = pin.Jlog6(residual.inverse()) @ J
    return np.asarray(J.T @ np.linalg.solve(J @ J.T + damping * np.eye(6), err)), J


def _reached(residual: pin.SE3, position_tolerance: float, orientation_tolerance: float) -> bool:
    return bool(
        np.linalg.norm(residual.translation) < position_tolerance
        and np.linalg.norm(pin.log3(residual.rotation)) < orientation_tolerance
    )


def solve_ik(
    robot: Robot,
    target: pin.SE3,
    seed: npt.ArrayLike | None = None,
    tolerance: float = 1e-10,
    max_iterations: int = 300,
    restarts: int = 8,
    margin: float = 0.05,
    position_tolerance: float = POSITION_TOLERANCE,
    orientation_tolerance: float = ORIENTATION_TOLERANCE,
) -> np.ndarray:
    """Joint positions [rad] that put the hand frame at ``target``.

    Damped least squares on ``log6`` of the hand error, within the joint limits shrunk by
    ``margin`` [rad], with a null-space pull to the seed for redundant arms; then a polish
    of plain Gauss-Newton steps without the pull (the pull leaks into the task through the
    damped projector, which stalls the error near 1e-8). Restarts from perturbed seeds
    (fixed random seed, so results are reproducible).

    Args:
        robot: the arm.
        target: the hand frame placement in the world.
        seed: start and null-space rest posture [rad] (default: the robot's home).
        tolerance: ``|log6|`` at which the iterations stop.
        max_iterations: per restart.
        restarts: perturbed restarts after the first try.
        margin: kept from each position limit [rad].
        position_tolerance: accepted hand position error [m].
        orientation_tolerance: accepted hand orientation error [rad].

    Raises:
        UnreachableGraspError: no solution within the limits; says by how much it misses.
    """
    if not np.all(np.isfinite(target.homogeneous)):
        raise UnreachableGraspError(robot.name, np.inf, np.inf)
    lo = robot.limits.position_lower + margin
    hi = robot.limits.position_upper - margin
    if seed is not None:
        robot.check_state(seed)
    seed = robot.home if seed is None else np.asarray(seed, dtype=float)
    rng = np.random.default_rng(0)
    best_q, best_err = seed.copy(), np.inf
    for attempt in range(restarts + 1):
        q = np.clip(seed if attempt == 0 else seed + rng.normal(0.0, 0.5, robot.nv), lo, hi)
        q0 = q.copy()
        for _ in range(max_iterations):
            err, _ = _error(robot, q, target)
            if np.linalg.norm(err) < tolerance:
                break
            dq, J = _step(robot, q, target, 1e-8 + 1e-3 * min(1.0, float(err @ err)))
            step = np.linalg.norm(dq)
            if step > 0.5:
                dq *= 0.5 / step
            if robot.is_redundant:
                JJt = J @ J.T + (1e-8 + 1e-3 * min(1.0, float(err @ err))) * np.eye(6)
                N = np.eye(robot.nv) - J.T @ np.linalg.solve(JJt, J)
                dq += N @ (0.1 * (q0 - q))
            q = np.clip(q + dq, lo, hi)
            if not np.all(np.isfinite(q)):
                break
        for _ in range(
            20 if np.all(np.isfinite(q)) else 0
        ):  # polish: no pull, a damping floor far below the tolerances
            err, _ = _error(robot, q, target)
            if np.linalg.norm(err) < tolerance:
                break
            dq, _ = _step(robot, q, target, 1e-12)
            q = np.clip(q + dq, lo, hi)
        if not np.all(np.isfinite(q)):
            continue
        err, residual = _error(robot, q, target)
        if np.linalg.norm(err) < best_err:
            best_q, best_err = q.copy(), float(np.linalg.norm(err))
        if _reached(residual, position_tolerance, orientation_tolerance):
            return q
    _, residual = _error(robot, best_q, target)
    raise UnreachableGraspError(
        robot.name,
        float(np.linalg.norm(residual.translation)),
        float(np.linalg.norm(pin.log3(residual.rotation))),
    )
