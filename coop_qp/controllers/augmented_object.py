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

Each formula is written once, as a block over arrays (:mod:`coop_qp.kernels.linalg`):
:func:`object_acceleration` (``F*``) and :func:`base_torques_block` (eqs. 54-55) here, the
object's and the arms' terms in :mod:`coop_qp.models.rigid_object` and
:mod:`coop_qp.arms.operational`, the split in the allocator's file. The readable methods
(:meth:`AugmentedObjectController.object_command`, ...) call them one by one; the compiled
tick (:class:`FastAugmented`, docs/performance.md) runs them composed in
:func:`augmented_law`, the allocator's own compiled split (or its ``allocate``) and
:func:`joint_torques_block`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin

from coop_qp.allocators import AllocationProblem, Allocator
from coop_qp.allocators.allocator import (
    Allocation,
    CompiledSplit,
    SplitInput,
    checked_allocation,
    declared_split,
)
from coop_qp.arms.friction import friction_feedforward, passive_torques, reference_joint_velocity
from coop_qp.arms.operational import MAX_CONDITION, effector_dynamics, point_jacobian
from coop_qp.controllers.arm_buffers import ArmArrays, ArmBuffers
from coop_qp.controllers.controller import Controller, ControlOutput
from coop_qp.controllers.gains import NullSpacePosture, ObjectTracking
from coop_qp.kernels import JIT, jit
from coop_qp.kernels.linalg import NOT_FINITE, OK, SINGULAR, cross, mv
from coop_qp.models.augmented_object import augmented_object
from coop_qp.models.contact import default_squeeze
from coop_qp.models.grasp import non_squeezing_projector
from coop_qp.models.rigid_object import object_dynamics, object_terms
from coop_qp.models.team import Team, TeamState
from coop_qp.models.trajectory import Reference, Trajectory, operational_reference, point_motion
from coop_qp.params import param
from coop_qp.spatial import pose_error, wrench_shift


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


class LawGains(NamedTuple):
    """The parameters the blocks of the law read (:meth:`of`).

    Attributes:
        Kp, Kd: (6,) the PD gains [1/s^2], [1/s] (position, then orientation).
        point: (3,) the operational point in the object frame [m].
        null_damping: [N m s/rad]; posture_gain: [N m/rad] (eq. 55).
        pooled: ``pool_arm_gravity``; friction_on: ``friction_compensation``.
    """

    Kp: np.ndarray
    Kd: np.ndarray
    point: np.ndarray
    null_damping: float
    posture_gain: float
    pooled: bool
    friction_on: bool

    @classmethod
    def of(cls, params: AugmentedObjectParams, point: np.ndarray) -> LawGains:
        """The record of ``params``, with ``point`` the operational point."""
        p = params
        return cls(
            Kp=np.array([p.kp] * 3 + [p.kp_rot] * 3, dtype=float),
            Kd=np.array([p.kd] * 3 + [p.kd_rot] * 3, dtype=float),
            point=np.asarray(point, dtype=float).copy(),
            null_damping=float(p.null_damping),
            posture_gain=float(p.posture_gain),
            pooled=bool(p.pool_arm_gravity),
            friction_on=bool(p.friction_compensation),
        )


@jit
def object_acceleration(
    a_d: np.ndarray,
    nu_d: np.ndarray,
    nu: np.ndarray,
    error: np.ndarray,
    gains: LawGains,
    bias: np.ndarray,
) -> np.ndarray:
    """``F* = a_d + K_d (nu_d - nu) + K_p e + K_I z`` (6,) [m/s^2; rad/s^2], the object's
    commanded acceleration at the operational point (eq. 28's ``F*``; ``bias`` the integral
    action :meth:`ObjectIntegral.bias`)."""
    return a_d + gains.Kd * (nu_d - nu) + gains.Kp * error + bias


@jit
def base_torques_block(
    J: np.ndarray,
    Jbar: np.ndarray,
    p: np.ndarray,
    g: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray,
    posture: np.ndarray,
    passive: tuple[np.ndarray, np.ndarray],
    nu_d: np.ndarray,
    gains: LawGains,
) -> tuple[bool, np.ndarray]:
    """``(ok, tau)``: arm i's torques (n,) [N m] besides ``J_i^T F_oi``: its own gravity
    ``J^T p_i`` (unpooled), the null-space term ``(I - J^T Jbar^T) Gamma_0`` of eqs. (54)-(55)
    (redundant arms), and the passive compensation (:func:`coop_qp.arms.friction.
    passive_torques`, ``passive = (damping, friction)``; ``ok`` False if it declines)."""
    n = J.shape[1]
    tau = np.zeros(n)
    if not gains.pooled:
        tau += mv(J.T, p)
    if n > 6:
        tau0 = -gains.null_damping * qd + g + gains.posture_gain * (posture - q)
        tau += tau0 - mv(J.T, mv(Jbar.T, tau0))
    ok = passive_torques(J, qd, passive[0], passive[1], nu_d, gains.friction_on, tau)
    return ok, tau


class TeamArrays(NamedTuple):
    """What the law reads of the team besides the arm terms (per arm zero-padded to m).

    Attributes:
        damping, friction: (N, m) joint damping [N m s/rad] and dry friction [N m].
        taubar: (N, m) torque limits [N m] (padding 1).
        grasp_inv_R, grasp_inv_t: (N, 3, 3), (N, 3) each grasp's inverse (object in hand).
        mass: [kg]; com: (3,) [m]; inertia: (3, 3) [kg m^2]: the believed object.
    """

    damping: np.ndarray
    friction: np.ndarray
    taubar: np.ndarray
    grasp_inv_R: np.ndarray
    grasp_inv_t: np.ndarray
    mass: float
    com: np.ndarray
    inertia: np.ndarray


class TickInput(NamedTuple):
    """One tick's object pose (from arm 0) and reference (world axes).

    Attributes:
        R, t: (3, 3), (3,) the object frame's placement [m].
        Rd, td, twist_d, acc_d: the reference placement, twist and acceleration.
        rot_error: (3,) ``log3(R_d R^T)`` [rad]; bias: (6,) ``K_I z`` [m/s^2; rad/s^2].
    """

    R: np.ndarray
    t: np.ndarray
    Rd: np.ndarray
    td: np.ndarray
    twist_d: np.ndarray
    acc_d: np.ndarray
    rot_error: np.ndarray
    bias: np.ndarray


class LawOutput(NamedTuple):
    """What :func:`augmented_law` fills (N arms, m the most joints).

    Attributes:
        split: the :class:`~coop_qp.allocators.allocator.SplitInput` the allocator reads
            (``F_o``, ``load``, ``own``, point Jacobians ``J``, ``base``, ``point`` filled).
        error: (6,) the object error ``[p_d - p; log3(R_d R^T)]`` [m; rad].
        nu_d: (6,) the desired twist of the operational point.
    """

    split: SplitInput
    error: np.ndarray
    nu_d: np.ndarray


@jit
def augmented_law(arms_: tuple, team_: tuple, gains_: tuple, tick_: tuple, out_: tuple) -> int:
    """The law up to the allocation: ``F*``, the augmented object (Lemma 2), ``F_o`` (eq. 28),
    each arm's own wrench and base torques; returns ``OK`` or why not (``NOT_FINITE``
    joint states, ``SINGULAR`` arm terms: the controller then runs its readable code).

    The records :class:`ArmArrays`, :class:`TeamArrays`, :class:`LawGains`,
    :class:`TickInput` and :class:`LawOutput` (its ``split`` a tuple too) come as plain tuples
    (numba types those several times faster than NamedTuples when called from Python).
    """
    arms, team, gains = ArmArrays(*arms_), TeamArrays(*team_), LawGains(*gains_)
    tick = TickInput(*tick_)
    out = LawOutput(SplitInput(*out_[0]), out_[1], out_[2])
    if not (np.all(np.isfinite(arms.q)) and np.all(np.isfinite(arms.qd))):
        return NOT_FINITE
    # The object's motion at the point, from arm 0's hand, and the reference's.
    twist = arms.twist[0].copy()
    twist[0:3] += cross(arms.twist[0, 3:6], tick.t - arms.t[0])
    p, nu, _ = point_motion(tick.R, tick.t, twist, np.zeros(6), gains.point)
    p_d, nu_d, a_d = point_motion(tick.Rd, tick.td, tick.twist_d, tick.acc_d, gains.point)
    error = out.error
    error[0:3] = p_d - p
    error[3:6] = tick.rot_error
    out.nu_d[:] = nu_d
    F_star = object_acceleration(a_d, nu_d, nu, error, gains, tick.bias)
    Lambda_l, mu_l, p_l = object_dynamics(
        team.mass, team.com, team.inertia, tick.R, twist[3:6], gains.point
    )
    s = out.split
    Lambda_s, mu_s, p_s = Lambda_l.copy(), mu_l.copy(), p_l.copy()
    for i in range(arms.dofs.shape[0]):
        n = arms.dofs[i]
        r = mv(arms.R[i], mv(team.grasp_inv_R[i], gains.point) + team.grasp_inv_t[i])
        J, Jdot_qd = point_jacobian(arms.J[i, :, :n], arms.Jdot[i], arms.twist[i], r)
        g = arms.g[i, :n]
        status, Lambda, mu, p_i, Jbar = effector_dynamics(
            arms.M[i, :n, :n], arms.nle[i, :n] - g, g, J, Jdot_qd, MAX_CONDITION
        )
        if status != OK:
            return status
        Lambda_s += Lambda
        mu_s += mu
        p_s += p_i
        s.J[i, :, :n] = J
        s.own[i] = mv(Lambda, F_star) + mu
        if gains.pooled:
            s.own[i] += p_i
        passive = (team.damping[i, :n], team.friction[i, :n])
        ok, base = base_torques_block(
            J,
            Jbar,
            p_i,
            g,
            arms.q[i, :n],
            arms.qd[i, :n],
            arms.posture[i, :n],
            passive,
            nu_d,
            gains,
        )
        if not ok:
            return SINGULAR
        s.base[i, :n] = base
    s.F_o[:] = mv(Lambda_s, F_star) + mu_s + (p_s if gains.pooled else p_l)
    s.load[:] = mv(Lambda_l, F_star) + mu_l + p_l
    s.point[:] = p
    return OK


@jit
def joint_torques_block(split: tuple, wrenches: np.ndarray, tau: np.ndarray) -> bool:
    """Eq. (54): ``tau_i = J_i^T F_oi + base_i`` (N, m) [N m] from the law's
    :class:`~coop_qp.allocators.allocator.SplitInput` (a plain tuple) and the split's
    ``wrenches`` (N, 6); True if a torque exceeds its joint's limit (the integral resets)."""
    s = SplitInput(*split)
    saturated = False
    for i in range(s.dofs.shape[0]):
        n = s.dofs[i]
        tau[i, :n] = mv(s.J[i, :, :n].T, wrenches[i]) + s.base[i, :n]
        saturated = saturated or bool(np.any(np.abs(tau[i, :n]) > s.taubar[i, :n]))
    return saturated


@dataclass(frozen=True)
class ObjectCommand:
    """What the object-level law computes at one tick (world axes, operational point)."""

    F_star: np.ndarray
    F_o: np.ndarray
    problem: AllocationProblem
    error: np.ndarray
    effectors: list  # list[EffectorTerms]
    Lambda_s: np.ndarray


class _FieldsRead:
    """``params`` as seen by the controller's constructor, recording which fields it reads:
    every field must reach a block's record or the code both paths run (the compiled path
    refuses a parameter that nothing read, naming it)."""

    def __init__(self, params: Any) -> None:
        self._params = params
        self.read: set[str] = set()

    def __getattr__(self, name: str) -> Any:
        self.read.add(name)
        return getattr(self._params, name)


class AugmentedObjectController(Controller):
    """Khatib's augmented-object controller with a pluggable allocator.

    Args:
        team: arms, grasps and the believed object.
        trajectory: desired object motion.
        allocator: how ``F_o`` is shared (alpha, equal, ...).
        params: gains.

    Attributes:
        fast_path, fast_path_refusal, reference_ticks: the compiled tick's name (None where
            it does not cover this controller), why not, and the ticks the readable code
            computed (a block declined them).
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
        p: Any = _FieldsRead(self.params)  # the only reader of the parameters
        self.point = (
            team.object.com.copy() if p.operational_point is None else np.array(p.operational_point)
        )
        self.gains = LawGains.of(p, self.point)
        self.Kp, self.Kd = self.gains.Kp, self.gains.Kd
        self.q_posture = [a.home for a in team.arms]
        pads = [pad for pad in team.pads if pad is not None]
        squeeze, self.squeeze_ki = p.squeeze, float(p.squeeze_ki)
        self.squeeze = 0.0
        if pads:
            self.squeeze = default_squeeze(team.object.mass, pads) if squeeze is None else squeeze
        self.squeeze_integral = np.zeros(team.n_arms)  # [N]
        self._t_prev: float | None = None
        dry = any(bool(np.any(a.friction > 0)) for a in team.arms)
        self.dry_friction = dry
        self.integral = ObjectIntegral(integral_gains(p, dry), np.full(6, p.integral_max))
        unread = sorted({f.name for f in dataclasses.fields(self.params)} - p.read)
        # The compiled tick where it covers this configuration (docs/performance.md).
        self.fast: FastAugmented | None = None
        self.fast_path: str | None = None
        self.fast_path_refusal = fast_augmented_refusal(self, unread)
        self.reference_ticks = 0
        if self.fast_path_refusal is None:
            self.fast = FastAugmented(self)
            self.fast_path = FAST_PATH

    def reset(self, state: TeamState) -> None:
        self.q_posture = [np.array(q, dtype=float) for q in state.q]
        self.squeeze_integral = np.zeros(self.team.n_arms)
        self._t_prev = None
        self.integral.reset()

    def object_command(self, t: float, state: TeamState) -> tuple[ObjectCommand, Reference, list]:
        """The object-level law: F*, F_o and the allocation problem (no allocation yet)."""
        team, gains = self.team, self.gains
        hands = team.hand_terms(state)
        obj = team.object_state(hands[0], 0)
        w = obj.twist[3:]
        p, nu, _ = point_motion(
            np.ascontiguousarray(obj.pose.rotation),
            obj.pose.translation,
            obj.twist,
            np.zeros(6),
            self.point,
        )
        ref = self.trajectory(t)
        p_d, nu_d, a_d = operational_reference(ref, self.point)
        error = pose_error(ref.pose, obj.pose)
        error[:3] = p_d - p
        F_star = object_acceleration(a_d, nu_d, nu, error, gains, self.integral.bias())
        effectors = team.effectors_at(hands, self.point)
        load = object_terms(team.object.inertial, obj.pose, w, self.point)
        aug = augmented_object(load, effectors)
        pooled = gains.pooled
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
        """Per arm, every torque besides ``J_i^T F_oi`` (:func:`base_torques_block`): own
        gravity (unpooled), the null-space terms of eq. (54)-(55) and the passive
        compensation [N m]; ``nu_d`` is the desired twist of the operational point
        (feed-forward friction compensation)."""
        out = []
        for i, (robot, e) in enumerate(zip(self.team.arms, effectors, strict=True)):
            q, qd = np.asarray(state.q[i], dtype=float), np.asarray(state.qd[i], dtype=float)
            # Eq. (53)'s reflected-load inverse equals e.Jbar (Woodbury identity, tested in
            # tests/models/test_augmented_object.py), so the cheaper one is used here.
            J = np.ascontiguousarray(e.arm.J)
            ok, tau = base_torques_block(
                J,
                e.Jbar,
                e.p,
                e.arm.g,
                q,
                qd,
                np.asarray(self.q_posture[i], dtype=float),
                (robot.damping, robot.friction),
                nu_d,
                self.gains,
            )
            if not ok:  # J J^T singular: the least-squares reference velocity instead
                qd_ref = reference_joint_velocity(J, nu_d)
                ok, tau = base_torques_block(
                    J,
                    e.Jbar,
                    e.p,
                    e.arm.g,
                    q,
                    qd,
                    np.asarray(self.q_posture[i], dtype=float),
                    (robot.damping, np.zeros(robot.nv)),
                    nu_d,
                    self.gains,
                )
                if self.gains.friction_on:
                    tau = tau + friction_feedforward(robot.friction, qd_ref)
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
        if measured is not None and self.squeeze_ki > 0 and dt > 0:
            internal = (P @ np.asarray(measured, dtype=float).reshape(-1)).reshape(n, 6)
            error = f_d - np.einsum("ij,ij->i", internal[:, :3], normals)
            self.squeeze_integral += self.squeeze_ki * error * dt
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


FAST_PATH = "augmented_object"
"""The name of the compiled tick (:class:`FastAugmented`) in a run's metrics."""


def fast_augmented_refusal(ctrl: AugmentedObjectController, unread: list[str]) -> str | None:
    """Why the compiled tick does not cover ``ctrl``, or None if it does; ``unread``: the
    parameter fields the constructor did not read (so no block would see them)."""
    if not JIT:
        return "the kernels are not compiled (numba missing or COOP_QP_NO_JIT=1)"
    if type(ctrl) is not AugmentedObjectController:
        return f"a subclass ({type(ctrl).__name__})"
    if unread:
        return f"parameters {unread} are read by no block"
    if ctrl.team.has_contacts:
        return "friction grasps (the contact squeeze and its PI loop)"
    for a in ctrl.team.arms:
        if a.nv < 6:
            return f"arm {a.name} has fewer than 6 joints"
    return None


class FastAugmented:
    """The compiled tick of an :class:`AugmentedObjectController`: the arms' Pinocchio terms
    (:class:`~coop_qp.controllers.arm_buffers.ArmBuffers`), :func:`augmented_law`, the
    allocator's compiled split (:func:`~coop_qp.allocators.allocator.declared_split`) or,
    where it declares none, its ``allocate`` as it is, then :func:`joint_torques_block`.

    :meth:`compute` returns None on a tick a block declines (the controller then runs its
    readable code and counts it); :meth:`covers` is False once the controller's team,
    trajectory, allocator or parameters are replaced by other objects. Without numba it runs
    the same blocks interpreted (the tests do; the controller does not build it then).
    """

    def __init__(self, ctrl: AugmentedObjectController) -> None:
        self.ctrl = ctrl
        self.team, self.trajectory = ctrl.team, ctrl.trajectory
        self.allocator, self.params = ctrl.allocator, ctrl.params
        self.split, self.split_refusal = declared_split(ctrl.allocator)
        team = ctrl.team
        self.arms = arms = ArmBuffers(team.arms)
        taubar = arms.pad([a.limits.torque for a in team.arms])
        taubar[taubar == 0.0] = 1.0  # padding only: never read for a real joint
        inv = [g.inverse() for g in team.grasps]
        self.grasp_inv0 = inv[0]
        obj = team.object.inertial
        self.team_arrays = TeamArrays(
            damping=arms.pad([a.damping for a in team.arms]),
            friction=arms.pad([a.friction for a in team.arms]),
            taubar=taubar,
            grasp_inv_R=np.array([g.rotation for g in inv]),
            grasp_inv_t=np.array([g.translation for g in inv]),
            mass=float(obj.mass),
            com=obj.com,
            inertia=obj.inertia,
        )
        N = team.n_arms
        split = SplitInput(
            F_o=np.zeros(6),
            load=np.zeros(6),
            own=np.zeros((N, 6)),
            J=np.zeros(arms.J.shape),
            dofs=arms.dofs,
            taubar=taubar,
            base=np.zeros(arms.q.shape),
            points=arms.t,
            point=np.zeros(3),
        )
        self.out = LawOutput(split=split, error=np.zeros(6), nu_d=np.zeros(6))
        # The records as plain tuples, made once (what the compiled blocks are called with).
        self._arms, self._team = tuple(arms.arrays), tuple(self.team_arrays)
        self._gains = tuple(ctrl.gains)
        self._out = (tuple(split), self.out.error, self.out.nu_d)
        self.tau = np.zeros(arms.q.shape)
        self.wrenches = np.zeros((N, 6))
        self.alpha = np.zeros(N)
        self._warm_up()

    def covers(self, ctrl: AugmentedObjectController) -> bool:
        """True while ``ctrl`` still has the objects this path was built for."""
        return (
            ctrl.allocator is self.allocator
            and ctrl.params is self.params
            and ctrl.team is self.team
            and ctrl.trajectory is self.trajectory
        )

    def _warm_up(self) -> None:
        """Load (or compile) the blocks now, at assembly, not in the first control tick."""
        for i, n in enumerate(self.arms.dofs_list):
            self.arms.M[i, :n, :n] = np.eye(n)
        self.arms.R[:] = np.eye(3)
        eye, zero3, zero6 = np.eye(3), np.zeros(3), np.zeros(6)
        if self._law((eye, zero3, eye.copy(), zero3, zero6, zero6, zero3, zero6)) == OK:
            self._allocate()

    def _law(self, tick: tuple) -> int:
        """:func:`augmented_law` of one tick's :class:`TickInput` (as a plain tuple)."""
        return int(augmented_law(self._arms, self._team, self._gains, tick, self._out))

    def _allocate(self) -> tuple[int, Allocation | None]:
        """The allocator's split of the law's output: ``(status, None)`` from its compiled
        split (into ``wrenches``, ``alpha``), else ``(OK, allocation)`` from ``allocate``."""
        if self.split is not None:
            split: CompiledSplit = self.split
            return int(split.split(self._out[0], split.options, self.wrenches, self.alpha)), None
        problem = self.problem()
        allocation = checked_allocation(
            self.allocator.allocate(problem), self.team.n_arms, self.allocator.name
        )
        self.wrenches[:] = allocation.wrenches
        return OK, allocation

    def problem(self) -> AllocationProblem:
        """The law's output as the :class:`AllocationProblem` an ``allocate`` reads."""
        s, dofs = self.out.split, self.arms.dofs_list
        return AllocationProblem(
            F_o=s.F_o.copy(),
            jacobians=tuple(s.J[i, :, :n].copy() for i, n in enumerate(dofs)),
            torque_limits=tuple(a.limits.torque for a in self.team.arms),
            own_wrenches=tuple(s.own.copy()),
            load_wrench=s.load.copy(),
            grasp_points=s.points.copy(),
            point=s.point.copy(),
            base_torques=tuple(s.base[i, :n].copy() for i, n in enumerate(dofs)),
            dry_friction=self.ctrl.dry_friction,
        )

    def compute(self, t: float, state: TeamState) -> ControlOutput | None:
        """The controller's output at ``t`` [s] for ``state``, or None (a block declined)."""
        ctrl = self.ctrl
        hands = self.arms.load(state.q, state.qd, ctrl.q_posture)
        if hands is None:
            return None
        pose = hands[0] * self.grasp_inv0
        ref = self.trajectory(t)
        R = pose.rotation
        # Rotations as C-ordered arrays (Pinocchio's are Fortran-ordered: another signature).
        c = np.ascontiguousarray
        rot_error = pin.log3(ref.pose.rotation @ R.T)
        tick = (c(R), pose.translation, c(ref.pose.rotation), ref.pose.translation, ref.twist,
                ref.acceleration, rot_error, ctrl.integral.bias())  # fmt: skip
        if self._law(tick) != OK:  # a TickInput as a plain tuple
            return None
        status, allocation = self._allocate()
        if status != OK:
            return None
        s = self.out.split
        saturated = joint_torques_block(self._out[0], self.wrenches, self.tau)
        ctrl.integral.update(t, self.out.error, bool(saturated))
        torques = tuple(self.tau[i, :n].copy() for i, n in enumerate(self.arms.dofs_list))
        info: dict[str, float | np.ndarray] = {"F_o": s.F_o.copy()}
        if allocation is not None:
            if allocation.alpha is not None:
                info["alpha"] = np.asarray(allocation.alpha, dtype=float).copy()
            info.update(allocation.info)
        elif self.split is not None and self.split.shares:
            info["alpha"] = self.alpha.copy()
        return ControlOutput(torques=torques, reference=ref, info=info)
