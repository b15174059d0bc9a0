"""What the QP knows at one tick: every arm's dynamics and hand kinematics, the believed
object's Newton-Euler terms at the operational point, and the desired acceleration.

Built from the team's state arrays only (the object's pose and twist from arm 0's
kinematics and its grasp); never from the simulator.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from coop_qp.arms.friction import passive_compensation, reference_joint_velocity
from coop_qp.arms.robot import ArmTerms, JointLimits
from coop_qp.models.grasp import non_squeezing_projector
from coop_qp.models.rigid_object import OperationalTerms, object_terms
from coop_qp.models.team import Team, TeamState
from coop_qp.models.trajectory import Reference, operational_reference
from coop_qp.spatial import cross, pose_error, twist_shift


def independent_rows(P: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """Rows of ``P`` (6N, 6N) to bound: every grasp's internal force and moment rows, minus
    the 3-row blocks that are zero or equal to +- an earlier kept block of the same kind.

    For two arms the internal forces are opposite (``f_2 = -f_1``): bounding both would add
    duplicate rows, which make the active-set solvers' problems degenerate. Whole blocks
    are compared, so the answer does not change when the object rotates (``R`` mixes the
    rows of a block only) and the QP keeps its dimensions from tick to tick.
    """
    scale = tol * max(float(np.max(np.abs(P), initial=0.0)), 1e-300)
    blocks = P.reshape(-1, 3, P.shape[1])
    kept: list[int] = []
    for j, block in enumerate(blocks):
        if np.max(np.abs(block)) <= scale:
            continue
        if any(
            k % 2 == j % 2
            and min(np.max(np.abs(block - blocks[k])), np.max(np.abs(block + blocks[k]))) <= scale
            for k in kept
        ):
            continue
        kept.append(j)
    return np.concatenate([np.arange(3 * j, 3 * j + 3) for j in kept]) if kept else np.zeros(0, int)


def rotate_projector(P_body: np.ndarray, R: np.ndarray) -> np.ndarray:
    """``P`` in world axes from ``P`` computed with the grasp points in the object frame.

    The non-squeezing decomposition is equivariant under rotations (isotropic virtual
    inertias), so ``P_world = Rb P_body Rb^T`` with ``Rb = blockdiag(R, ..., R)``; this
    saves evaluating the inverse every tick (tested against :func:`non_squeezing_projector`).
    """
    n = P_body.shape[0]
    Rb = np.zeros((n, n))
    for k in range(0, n, 3):
        Rb[k : k + 3, k : k + 3] = R
    return Rb @ P_body @ Rb.T


@dataclass(frozen=True)
class ArmModel:
    """One arm at one tick, world-aligned axes.

    Attributes:
        terms: ``A`` [kg m^2], ``b`` and ``g`` [N m], hand Jacobian ``J`` and ``Jdot_qd``
            [m/s^2; rad/s^2] at the hand frame origin (the grasp point).
        compensation: torques [N m] that cancel the URDF's damping and friction; they are
            part of the commanded torque, so they count against the limit.
        limits: the arm's joint limits.
        q, qd: joint positions [rad] and velocities [rad/s].
        q_posture: posture the null space holds [rad].
    """

    terms: ArmTerms
    compensation: np.ndarray
    limits: JointLimits
    q: np.ndarray
    qd: np.ndarray
    q_posture: np.ndarray

    @property
    def n(self) -> int:
        return int(self.q.shape[0])

    @property
    def torque_limit(self) -> np.ndarray:
        return self.limits.torque

    @property
    def bias(self) -> np.ndarray:
        """``b + g + compensation`` [N m]: the commanded torque at zero qdd and wrench."""
        return self.terms.b + self.terms.g + self.compensation


@dataclass(frozen=True)
class ObjectModel:
    """The believed object at one tick, at the operational point O, world axes.

    Attributes:
        terms: ``Lambda a + mu + p = sum_i W_i F_i``
            (:func:`coop_qp.models.rigid_object.object_terms`).
        point: O [m].
        omega: angular velocity [rad/s].
        grasp_points: (N, 3) hand frame origins [m].
        desired_acceleration: ``F* = a_d + K_d (nu_d - nu) + K_p e`` [m/s^2; rad/s^2].
        error: ``[p_d - p; log3(R_d R^T)]`` of O [m; rad].
        mass: believed mass [kg] (scales the Newton-Euler rows).
        internal: (6N, 6N) ``P = I - W^+ W``, the internal part ``P F`` of the stacked grasp
            wrenches (:func:`non_squeezing_projector`).
        internal_rows: the rows of ``P`` that are bounded (:func:`independent_rows`).
    """

    terms: OperationalTerms
    point: np.ndarray
    omega: np.ndarray
    grasp_points: np.ndarray
    desired_acceleration: np.ndarray
    error: np.ndarray
    mass: float
    internal: np.ndarray
    internal_rows: np.ndarray

    @property
    def lever_arms(self) -> np.ndarray:
        """(N, 3) ``r_i = p_i - O`` [m]."""
        return self.grasp_points - self.point[None, :]

    def grasp_acceleration_bias(self, i: int) -> np.ndarray:
        """``[w x (w x r_i); 0]``: grasp point i's classical acceleration at ``a = 0``."""
        r = self.lever_arms[i]
        out = np.zeros(6)
        out[:3] = cross(self.omega, cross(self.omega, r))
        return out


@dataclass(frozen=True)
class TickModel:
    """Everything one QP is built from."""

    arms: tuple[ArmModel, ...]
    object: ObjectModel
    reference: Reference
    twist: np.ndarray  # measured twist of O [m/s; rad/s]

    @property
    def n_arms(self) -> int:
        return len(self.arms)


def tick_model(
    team: Team,
    state: TeamState,
    reference: Reference,
    point: np.ndarray,
    Kp: np.ndarray,
    Kd: np.ndarray,
    q_posture: Sequence[np.ndarray],
    friction_compensation: bool = True,
    internal_body: np.ndarray | None = None,
    internal_rows: np.ndarray | None = None,
) -> TickModel:
    """The QP's view of the team at one tick.

    Args:
        team: arms, grasps and the believed object.
        state: measured joint state.
        reference: desired object frame motion at this tick.
        point: operational point O in the object frame [m].
        Kp: (6,) stiffness [1/s^2], Kd: (6,) damping [1/s] of the object tracking.
        q_posture: per arm, the posture held in the null space [rad].
        friction_compensation: cancel the URDF dry friction feed-forward.
        internal_body: the internal-wrench projector for the grasp points in the object
            frame (:func:`rotate_projector`); None: computed from the measured grasp points.
        internal_rows: the rows of the projector to bound; None: :func:`independent_rows`.
    """
    hands = team.hand_terms(state)
    obj = team.object_state(hands[0], 0)
    R = obj.pose.rotation
    rc = R @ point
    p = obj.pose.translation + rc
    w = obj.twist[3:]
    nu = np.concatenate([obj.twist[:3] + cross(w, rc), w])
    p_d, nu_d, a_d = operational_reference(reference, point)
    error = pose_error(reference.pose, obj.pose)
    error[:3] = p_d - p
    a_star = a_d + Kd * (nu_d - nu) + Kp * error
    load = object_terms(team.object.inertial, obj.pose, w, point)
    grasp_points = team.grasp_points(hands)
    arms = []
    for i, (robot, h) in enumerate(zip(team.arms, hands, strict=True)):
        q, qd = np.asarray(state.q[i], dtype=float), np.asarray(state.qd[i], dtype=float)
        qd_ref = None
        if friction_compensation and np.any(robot.friction):
            J_o = twist_shift(p - grasp_points[i]) @ h.J  # O as a point of the hand
            qd_ref = reference_joint_velocity(J_o, nu_d)
        comp = passive_compensation(robot, qd, qd_ref, friction_compensation)
        arms.append(ArmModel(h, comp, robot.limits, q, qd, np.asarray(q_posture[i], dtype=float)))
    if internal_body is None:
        internal = non_squeezing_projector(grasp_points)
    else:
        internal = rotate_projector(internal_body, R)
    if internal_rows is None:
        internal_rows = independent_rows(internal)
    obj_model = ObjectModel(
        terms=load,
        point=p,
        omega=w.copy(),
        grasp_points=grasp_points,
        desired_acceleration=a_star,
        error=error,
        mass=team.object.mass,
        internal=internal,
        internal_rows=internal_rows,
    )
    return TickModel(tuple(arms), obj_model, reference, nu)
