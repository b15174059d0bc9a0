"""Operational-space control of the augmented object (Khatib 1988, eqs. 28 and 48-55).

At the object operational point O (default: the believed centre of mass), world axes:

    F*   = a_d + K_d (nu_d - nu) + K_p e + K_I int e dt,   e = [p_d - p; log3(R_d R^T)]
    F_o  = Lambda_s F* + mu_s + p_s                                    (eq. 28 / 48)
    F_oi = allocation of F_o among the arms (alpha: eqs. 30-37)
    Gamma_i = J_i^T F_oi + (I - J_i^T Jbar_i^T) Gamma_i0 + D_i qd_i    (eq. 54)
    Gamma_i0 = -K_null qd_i + g_i + K_posture (q_i0 - q_i)             (eq. 55)

Departure from the paper (``pool_arm_gravity = false``, the default): each arm's gravity is
cancelled in its own joint space, ``Gamma_i += g_i`` (of which ``J_i^T p_i`` is the
operational part and the rest is eq. 55's null-space ``g_i``), and ``p_s`` keeps only the
object's weight. The object moves the same (``sum Jbar_i^T g_i = sum p_i``), but pooling
``p_i`` in ``p_s`` and sharing it by ``alpha`` makes arm j carry part of arm i's weight
through the object: an internal wrench and, on the default task, a Panda wrist over its
limit. ``pool_arm_gravity = true`` reproduces the paper as printed.

``Jbar_i`` uses the reflected load ``A_plus_i`` (eqs. 52-53); the last null-space term holds
the initial posture; ``D_i qd_i`` cancels the joint damping and dry friction the URDF
declares. With an exact model the object's error dynamics are ``e'' + K_d e' + K_p e = 0``.
The integral ``K_I int e dt`` (:class:`ObjectIntegral`: anti-windup, reset on saturation) is
on by default only where an arm has dry friction, which the feed-forward compensation
cannot cancel at rest: a steady error that only an integral removes.
The object's state comes from arm 0's kinematics and its grasp.

Friction grasps: an allocator that knows no friction (``alpha``, ``equal``, ...;
``Allocator.contact_squeeze``) gets a squeeze added in ``null(W)``: every pad pushes along
its inward normal ``n_i`` with ``f_i``, projected by the non-squeezing projector ``P``,
``F_c += P [f_1 n_1; ...]`` (the adaptive paper's ``f_d`` along the grasp line for two
arms). ``f_i = f_d + k_I int (f_d - n_i . (P F_c,meas)_i) dt``: a PI outer loop on the
measured grasp wrenches keeps the squeeze where it was asked (the integral clamped to
``+-f_d``, anti-windup). Default ``f_d = 2 m g / (N mu_c)``
(:func:`coop_qp.models.contact.default_squeeze`). ``non_squeezing`` keeps its definition
(no internal force) and ``qp`` sets the squeeze by the cones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coop_qp.allocators import AllocationProblem, Allocator
from coop_qp.allocators.allocator import checked_allocation
from coop_qp.arms.friction import passive_compensation, reference_joint_velocity
from coop_qp.controllers.controller import Controller, ControlOutput
from coop_qp.controllers.fast_augmented import fast_augmented_path
from coop_qp.controllers.gains import NullSpacePosture, ObjectTracking
from coop_qp.models.augmented_object import (
    augmented_object,
    null_space_projector,
)
from coop_qp.models.contact import default_squeeze
from coop_qp.models.grasp import non_squeezing_projector
from coop_qp.models.rigid_object import object_terms
from coop_qp.models.team import Team, TeamState
from coop_qp.models.trajectory import Reference, Trajectory, operational_reference
from coop_qp.params import param
from coop_qp.spatial import cross, pose_error, wrench_shift


@dataclass(frozen=True)
class AugmentedObjectParams(NullSpacePosture, ObjectTracking):
    """Gains of the augmented-object controller (``[controller]`` table)."""

    pool_arm_gravity: bool = param(
        False,
        help="as printed in the paper: the arms' gravity p_i enters p_s and is shared by the "
        "allocator; default false: each arm cancels its own gravity g_i in joint space",
    )
    squeeze: float | None = param(
        None,
        unit="N",
        nonnegative=True,
        help="friction grasps: normal force of each pad added in null(W) to a closed-form "
        "split; unset: 2 m g / (N mu / sqrt 2)",
    )
    squeeze_ki: float = param(
        20.0,
        unit="1/s",
        nonnegative=True,
        help="friction grasps: integral gain on the measured squeeze (0: feed-forward only)",
    )
    ki: float | None = param(
        None,
        unit="1/s^3",
        nonnegative=True,
        help="integral gain on the object position error (anti-windup, reset on saturation); "
        "unset: kp kd / 2 where an arm has dry friction, else 0",
    )
    ki_rot: float | None = param(
        None,
        unit="1/s^3",
        nonnegative=True,
        help="integral gain on the object orientation error; unset: kp_rot kd_rot / 2 where "
        "an arm has dry friction (ki if ki is set), else 0",
    )
    integral_max: float = param(
        10.0,
        unit="m/s^2 or rad/s^2",
        positive=True,
        help="anti-windup: the largest integral action per axis",
    )


KI_FRACTION = 0.5
"""The default integral gain of a team with dry friction, as a fraction of ``kp kd``: with an
exact model each axis is ``s^3 + kd s^2 + kp s + ki``, Hurwitz for ``ki < kd kp`` (Routh);
half of it (8000 1/s^3 with the default gains) breaks the arms' stiction in a few tenths of
a second without making the loop unstable for any ``kp``, ``kd``."""


class ObjectIntegral:
    """Integral action on the object error: ``F* += K_I z``, ``z = int e dt`` [m s; rad s].

    Dry friction holds an arm still against a small command, so a PD on the object leaves
    a steady error that the feed-forward compensation (from the reference velocity, zero at
    rest) cannot remove; the integral does. Anti-windup: ``|K_I z|`` is clamped to
    ``integral_max`` per axis; a tick whose commanded torques exceed a joint's limit resets
    ``z`` to zero (the actuator clips them, so integrating would only wind up). Explicit
    Euler: tick ``k`` uses ``z`` of the ticks before it, then adds ``e_k dt``.

    Args:
        ki: (6,) gains [1/s^3] (zero: no integral on that axis).
        limit: (6,) the largest ``|K_I z|`` [m/s^2; rad/s^2].
    """

    def __init__(self, ki: np.ndarray, limit: np.ndarray) -> None:
        self.ki = np.asarray(ki, dtype=float).copy()
        self.limit = np.asarray(limit, dtype=float).copy()
        self.active = bool(np.any(self.ki > 0))
        self.z = np.zeros(6)
        self._t_prev: float | None = None

    def reset(self) -> None:
        self.z[:] = 0.0
        self._t_prev = None

    def bias(self) -> np.ndarray:
        """``K_I z`` (6,) [m/s^2; rad/s^2], added to ``F*``."""
        return self.ki * self.z

    def update(self, t: float, error: np.ndarray, saturated: bool) -> None:
        """Integrate tick ``t``'s error ``[p_d - p; log3(R_d R^T)]`` [m; rad]."""
        if not self.active:
            return
        dt = 0.0 if self._t_prev is None else max(t - self._t_prev, 0.0)
        self._t_prev = t
        if saturated:
            self.z[:] = 0.0
            return
        self.z += error * dt
        on = self.ki > 0
        bound = np.where(on, self.limit / np.where(on, self.ki, 1.0), 0.0)
        np.clip(self.z, -bound, bound, out=self.z)


def integral_gains(params: AugmentedObjectParams, dry_friction: bool) -> np.ndarray:
    """(6,) the integral gains [1/s^3] the parameters give: where unset, ``KI_FRACTION kp kd``
    (``kp_rot kd_rot``) if the team has dry friction, else 0."""
    p = params
    ki = p.ki if p.ki is not None else (KI_FRACTION * p.kp * p.kd if dry_friction else 0.0)
    ki_rot = p.ki_rot
    if ki_rot is None:
        ki_rot = KI_FRACTION * p.kp_rot * p.kd_rot if dry_friction and p.ki is None else ki
    return np.array([ki] * 3 + [ki_rot] * 3)


@dataclass(frozen=True)
class ObjectCommand:
    """What the object-level law computes at one tick (world axes, operational point)."""

    F_star: np.ndarray
    F_o: np.ndarray
    problem: AllocationProblem
    error: np.ndarray
    effectors: list  # list[EffectorTerms]
    Lambda_s: np.ndarray


class AugmentedObjectController(Controller):
    """Khatib's augmented-object controller with a pluggable allocator.

    Args:
        team: arms, grasps and the believed object.
        trajectory: desired object motion.
        allocator: how ``F_o`` is shared (alpha, equal, ...).
        params: gains.
    """

    name = "augmented_object"

    def __init__(
        self,
        team: Team,
        trajectory: Trajectory,
        allocator: Allocator,
        params: AugmentedObjectParams | None = None,
    ) -> None:
        self.team = team
        self.trajectory = trajectory
        self.allocator = allocator
        self.params = params or AugmentedObjectParams()
        p = self.params
        self.point = (
            team.object.com.copy() if p.operational_point is None else np.array(p.operational_point)
        )
        self.Kp = np.array([p.kp] * 3 + [p.kp_rot] * 3)
        self.Kd = np.array([p.kd] * 3 + [p.kd_rot] * 3)
        self.q_posture = [a.home for a in team.arms]
        pads = [pad for pad in team.pads if pad is not None]
        self.squeeze = 0.0
        if pads:
            self.squeeze = (
                default_squeeze(team.object.mass, pads) if p.squeeze is None else p.squeeze
            )
        self.squeeze_integral = np.zeros(team.n_arms)  # [N]
        self._t_prev: float | None = None
        dry = any(bool(np.any(a.friction > 0)) for a in team.arms)
        self.dry_friction = dry
        self.integral = ObjectIntegral(integral_gains(p, dry), np.full(6, p.integral_max))
        # The compiled tick where it covers this configuration (docs/performance.md).
        self.fast, self.fast_path_refusal = fast_augmented_path(
            self, AugmentedObjectController, AugmentedObjectParams
        )
        self.fast_path = None if self.fast is None else "augmented_tick"

    def reset(self, state: TeamState) -> None:
        self.q_posture = [np.array(q, dtype=float) for q in state.q]
        self.squeeze_integral = np.zeros(self.team.n_arms)
        self._t_prev = None
        self.integral.reset()

    def object_command(self, t: float, state: TeamState) -> tuple[ObjectCommand, Reference, list]:
        """The object-level law: F*, F_o and the allocation problem (no allocation yet)."""
        team = self.team
        hands = team.hand_terms(state)
        obj = team.object_state(hands[0], 0)
        R = obj.pose.rotation
        rc = R @ self.point
        p = obj.pose.translation + rc
        w = obj.twist[3:]
        nu = np.concatenate([obj.twist[:3] + cross(w, rc), w])
        ref = self.trajectory(t)
        p_d, nu_d, a_d = operational_reference(ref, self.point)
        error = pose_error(ref.pose, obj.pose)
        error[:3] = p_d - p
        F_star = a_d + self.Kd * (nu_d - nu) + self.Kp * error + self.integral.bias()
        effectors = team.effectors_at(hands, self.point)
        load = object_terms(team.object.inertial, obj.pose, w, self.point)
        aug = augmented_object(load, effectors)
        pooled = self.params.pool_arm_gravity
        F_o = aug.Lambda @ F_star + aug.mu + (aug.p if pooled else load.p)
        problem = AllocationProblem(
            F_o=F_o,
            jacobians=tuple(e.arm.J for e in effectors),
            torque_limits=tuple(a.limits.torque for a in team.arms),
            own_wrenches=tuple(
                e.Lambda @ F_star + e.mu + (e.p if pooled else 0.0) for e in effectors
            ),
            load_wrench=load.Lambda @ F_star + load.mu + load.p,
            grasp_points=team.grasp_points(hands),
            point=p,
            base_torques=self.base_torques(effectors, state, nu_d),
            pads=team.pads if team.has_contacts else (),
            grasp_rotations=tuple(h.pose.rotation for h in hands) if team.has_contacts else (),
            dry_friction=self.dry_friction,
        )
        cmd = ObjectCommand(F_star, F_o, problem, error, effectors, aug.Lambda)
        return cmd, ref, hands

    def base_torques(
        self, effectors: list, state: TeamState, nu_d: np.ndarray
    ) -> tuple[np.ndarray, ...]:
        """Per arm, every torque besides ``J_i^T F_oi``: own gravity (unpooled), the null-space
        terms of eq. (54)-(55) and the passive compensation [N m]; ``nu_d`` is the desired
        twist of the operational point (feed-forward friction compensation)."""
        p = self.params
        out = []
        for i, (robot, e) in enumerate(zip(self.team.arms, effectors, strict=True)):
            q, qd = state.q[i], state.qd[i]
            # Unpooled: arm i's own gravity wrench p_i is added to its share, not shared.
            tau = np.zeros(robot.nv) if p.pool_arm_gravity else e.arm.J.T @ e.p
            if robot.is_redundant:
                # Eq. (53)'s reflected-load inverse equals e.Jbar (Woodbury identity, tested in
                # tests/models/test_augmented_object.py), so the cheaper one is used here.
                tau0 = -p.null_damping * qd + e.arm.g + p.posture_gain * (self.q_posture[i] - q)
                tau = tau + null_space_projector(e, e.Jbar) @ tau0
            qd_ref = reference_joint_velocity(e.arm.J, nu_d) if np.any(robot.friction) else None
            tau = tau + passive_compensation(robot, qd, qd_ref, p.friction_compensation)
            out.append(tau)
        return tuple(out)

    def saturated(self, torques: tuple[np.ndarray, ...]) -> bool:
        """True if a commanded torque exceeds its joint's limit (the integral resets)."""
        return any(
            bool(np.any(np.abs(tau) > a.limits.torque))
            for tau, a in zip(torques, self.team.arms, strict=True)
        )

    @staticmethod
    def joint_torques(cmd: ObjectCommand, wrenches: np.ndarray) -> tuple[np.ndarray, ...]:
        """Eq. (54): ``Gamma_i = J_i^T F_oi + base torques``."""
        return tuple(
            e.arm.J.T @ w + base
            for e, w, base in zip(cmd.effectors, wrenches, cmd.problem.base_torques, strict=True)
        )

    def contact_squeeze(
        self, t: float, problem: AllocationProblem, measured: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The squeeze added to a closed-form split on friction grasps (module docstring).

        Returns:
            (N, 6) the per-arm wrenches at the operational point to add [N; N m] (their sum
            is zero) and (N,) each pad's commanded normal force [N] (0 for welds).
        """
        n = problem.n_arms
        dt = 0.0 if self._t_prev is None else max(t - self._t_prev, 0.0)
        self._t_prev = t
        pts = problem.grasp_points
        P = non_squeezing_projector(pts)
        normals = np.zeros((n, 3))
        pad = np.array([p is not None for p in problem.pads])
        for i in np.flatnonzero(pad):
            normals[i] = problem.grasp_rotations[i][:, 2]
        f_d = self.squeeze
        if measured is not None and self.params.squeeze_ki > 0 and dt > 0:
            internal = (P @ np.asarray(measured, dtype=float).reshape(-1)).reshape(n, 6)
            error = f_d - np.einsum("ij,ij->i", internal[:, :3], normals)
            self.squeeze_integral += self.params.squeeze_ki * error * dt
            np.clip(self.squeeze_integral, -f_d, f_d, out=self.squeeze_integral)
        force = np.where(pad, f_d + self.squeeze_integral, 0.0)
        raw = np.zeros((n, 6))
        raw[:, :3] = force[:, None] * normals
        F_c = (P @ raw.reshape(-1)).reshape(n, 6)
        out = np.array([wrench_shift(pts[i] - problem.point) @ F_c[i] for i in range(n)])
        return out, force

    def compute(self, t: float, state: TeamState) -> ControlOutput:
        if self.fast is not None and self.fast.covers(self):
            out = self.fast.compute(t, state)
            if out is not None:
                return out
        self.reference_ticks += 1
        cmd, ref, _ = self.object_command(t, state)
        allocation = checked_allocation(
            self.allocator.allocate(cmd.problem), self.team.n_arms, self.allocator.name
        )
        wrenches = allocation.wrenches
        info: dict[str, float | np.ndarray] = {"F_o": cmd.F_o}
        if self.team.has_contacts and self.allocator.contact_squeeze:
            extra, force = self.contact_squeeze(t, cmd.problem, state.grasp_wrenches)
            wrenches = wrenches + extra
            info["squeeze_force"] = force
        torques = self.joint_torques(cmd, wrenches)
        self.integral.update(t, cmd.error, self.saturated(torques))
        if allocation.alpha is not None:
            info["alpha"] = allocation.alpha
        info.update(allocation.info)
        return ControlOutput(torques=torques, reference=ref, info=info)
