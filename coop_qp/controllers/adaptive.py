"""Adaptive control of two arms carrying an unknown object, with internal-force control.

The adaptive paper (``docs/adaptive.md``, NOTES.md), sections 2-4, in the provably stable
Slotine-Li form. Coordinates: hand 1's pose and twist ``nu_1 = [v_1; w]`` at grasp point 1,
world axes. With ``e = [p_1 - p_1d; log3(R_1 R_1d^T)]`` [m; rad], ``R_e = R_1 R_1d^T``:

    nu_r  = [v_1d - lambda e_p; R_e w_d - lambda_R e_R]          reference twist
    a_r   = d/dt nu_r (exact, along the measured motion)
    s     = nu_1 - nu_r                                          sliding twist
    v     = Y(z, nu, nu_r, a_r) theta_hat - K_D s                object command at p_1
    theta_hat' = -Gamma Y^T s, projected on {J(theta) >= 0}      adaptation (projection)
                 (frozen on ticks whose torques exceed a limit: the actuator clips them)
    [u_m1, u_m2] = minimum-norm split of v (corrected 4.19-4.20), or weighted by 1/taubar
    u_f   = P (f_d - K_fp e_f - K_fI int e_f),  e_f = P F_c - f_d    internal force (4.3)
            (P: the paper's I - W_A^+ W, or Erhart-Hirche's, ``internal_split``)
    u_i   = Lambda_i a_r,i + mu_i - 1/2 dLambda_i/dt s_i + u_mi + u_fi     hand i
    Gamma_i = J_i^T u_i + g_i + (I - J_i^T Jbar_i^T) Gamma_i0 + D_i qd_i   joint torques

``a_r,i``, ``nu_r,i`` are the reference moved rigidly to hand i (``T_i``), ``s_i = nu_i - nu_r,i``;
``Gamma_i0`` holds the initial posture of a redundant arm in its null space. With the
object's true dynamics ``Y(z, nu, nu_r, a_r) theta = H_o a_r + C_o nu_r + g_o`` (``C_o`` of
Niemeyer-Slotine, ``dH_o/dt - 2 C_o`` skew), the closed loop is
``sum_i T_i^T (Lambda_i s_i' + 1/2 dLambda_i/dt s_i) + H_o s' + C_o s = Y theta_tilde - K_D s``,
and ``V = sum_i 1/2 s_i^T Lambda_i s_i + 1/2 s^T H_o s + 1/2 theta_tilde^T Gamma^-1 theta_tilde``
has ``dV/dt = -s^T K_D s`` (the projection is orthogonal in the ``Gamma^-1`` metric onto a
convex set that holds the truth, the physically consistent parameters, so it cannot increase
V; :class:`coop_qp.models.regressor.ConsistentProjection`). So ``s -> 0``, ``e -> 0`` and
the estimates stay bounded; they converge to the truth only if the motion excites them.
``u_f`` lies in ``null(W)`` (``W P = 0``), so it does not enter the motion loop.

The object's state comes from arm 1's kinematics; the internal wrench from the hands'
wrist wrenches ``F_c`` (``TeamState.grasp_wrenches``, one tick old). ``summary`` also
reports the true parameters of the task: they are never used to compute a torque.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from coop_qp.arms.friction import passive_compensation, reference_joint_velocity
from coop_qp.arms.operational import effector_terms
from coop_qp.controllers.controller import Controller, ControlOutput
from coop_qp.controllers.fast_adaptive import fast_adaptive_path
from coop_qp.controllers.gains import NullSpacePosture, PassiveCompensation
from coop_qp.models.augmented_object import null_space_projector
from coop_qp.models.closed_chain import OperationalInertiaRate, hand_maps
from coop_qp.models.grasp import (
    InternalSplit,
    MotionSplitRule,
    min_norm_split,
    squeeze_wrench,
    torque_weighted_split,
    two_arm_projector,
)
from coop_qp.models.regressor import (
    ConsistentProjection,
    DensitySupport,
    box_support,
    inertial_from_parameters,
    object_regressor,
)
from coop_qp.models.team import Team, TeamState
from coop_qp.models.trajectory import Reference, Trajectory, operational_reference
from coop_qp.params import param
from coop_qp.spatial import cross

if TYPE_CHECKING:
    pass


class MassSupport(enum.Enum):
    """Where the adaptive estimate's mass may lie (:func:`estimate_support`)."""

    BOX = "box"  # inside the object's box (its size in the task file)
    ELLIPSOID = "ellipsoid"  # inside the box and the declared ellipsoid ``support_semi_axes``
    ANY = "any"  # any rigid body (J >= 0 only), wherever its mass


@dataclass(frozen=True)
class AdaptiveParams(NullSpacePosture, PassiveCompensation):
    """Gains of the adaptive controller (``[controller]`` table, ``type = "adaptive"``)."""

    lam: float = param(10.0, unit="1/s", positive=True, help="position error bandwidth lambda")
    lam_rot: float = param(10.0, unit="1/s", positive=True, help="orientation error bandwidth")
    kd: float = param(300.0, unit="N s/m", positive=True, help="K_D on the sliding velocity")
    kd_rot: float = param(30.0, unit="N m s/rad", positive=True, help="K_D on the sliding spin")
    adaptation: bool = param(True, help="adapt the object parameters (false: fixed belief)")
    gamma: float = param(
        10.0, unit="kg^2/J", nonnegative=True, help="adaptation gain of the mass (Gamma scale)"
    )
    gamma_length: float = param(
        0.45,
        unit="m",
        positive=True,
        help="length l of the adaptation metric: m c gets gamma l^2/2, the inertia ~gamma l^4",
    )
    projection: bool = param(
        True, help="project the estimates onto the physically consistent set (J >= 0)"
    )
    mass_support: MassSupport = param(
        MassSupport.BOX,
        help="where the estimate's mass may lie: 'box' (inside the object's box: the centre "
        "of mass too), 'ellipsoid' (also inside support_semi_axes), 'any' (J >= 0 only)",
    )
    support_semi_axes: np.ndarray | None = param(
        None,
        unit="m",
        length=3,
        help="semi-axes of a bounding ellipsoid of the mass (object frame, at its origin), "
        "for mass_support = 'ellipsoid'",
    )
    density_max: float | None = param(
        8000.0,
        unit="kg/m^3",
        positive=True,
        help="bound on the estimated mass: density_max x the box's volume (default: a solid "
        "steel box); unset: no mass bound (mass_support 'box' or 'ellipsoid')",
    )
    f_d: float = param(20.0, unit="N", help="squeeze along the line between the grasps")
    f_d_amplitude: float = param(0.0, unit="N", help="amplitude of a sine added to f_d")
    f_d_frequency: float = param(0.5, unit="Hz", positive=True, help="frequency of that sine")
    f_d_ramp: float = param(0.5, unit="s", nonnegative=True, help="fade-in of f_d")
    internal_split: InternalSplit = param(
        InternalSplit.PAPER,
        help="internal wrench definition: 'paper' (P = I - W_A^+ W) or 'non_squeezing' "
        "(Erhart-Hirche)",
    )
    force_control: bool = param(True, help="PI on the internal wrench (false: feedforward only)")
    kf_p: float = param(0.3, nonnegative=True, help="proportional internal-force gain, < 1")
    kf_i: float = param(50.0, unit="1/s", nonnegative=True, help="integral internal-force gain")
    motion_split: MotionSplitRule = param(
        MotionSplitRule.MIN_NORM,
        help="share of v: 'min_norm' (paper 4.19-4.20) or 'torque_weighted' (weighted by "
        "1/taubar through each arm's Jacobian: the weaker arm carries less)",
    )
    freeze_when_saturated: bool = param(
        True,
        help="skip the adaptation on ticks whose commanded torque exceeds a limit (the "
        "simulator clips it, so the error no longer follows from theta_hat)",
    )

    def __post_init__(self) -> None:
        if not 1e-3 <= self.gamma_length <= 1e3:
            raise ValueError(
                f"gamma_length = {self.gamma_length} m must lie between 1e-3 and 1e3 m: it is "
                "the object's length scale in the adaptation metric, whose inertia terms go as "
                "l^4 (beyond, the metric is singular in floating point)."
            )
        if self.mass_support is MassSupport.ELLIPSOID and self.support_semi_axes is None:
            raise ValueError(
                "mass_support = 'ellipsoid' needs support_semi_axes (3 lengths [m]): give "
                "them, or use mass_support = 'box'."
            )
        if self.kf_p >= 1.0:
            raise ValueError(
                f"kf_p = {self.kf_p} must be below 1: the wrist wrenches are one tick old, and "
                "a proportional gain of 1 or more makes the internal-force loop oscillate."
            )


def estimate_support(params: AdaptiveParams, size: np.ndarray) -> DensitySupport | None:
    """The set the estimates are projected on, beyond ``J >= 0``: the object's box of edge
    lengths ``size`` [m] (object frame, centred on its origin, like the simulated box), the
    declared ellipsoid, and the mass bound ``density_max`` x the box's volume; None for
    ``mass_support = 'any'``. The report checks the estimates against the same set."""
    if params.mass_support is MassSupport.ANY:
        return None
    size = np.asarray(size, dtype=float)
    volume = float(np.prod(size))
    mass_max = None if params.density_max is None else params.density_max * volume
    axes = params.support_semi_axes if params.mass_support is MassSupport.ELLIPSOID else None
    return box_support(0.5 * size, axes, mass_max)


@dataclass(frozen=True)
class DesiredSqueeze:
    """``f_d(t) = w(t) (f_0 + a sin(2 pi f t))`` [N], ``w`` a linear fade-in over ``ramp`` [s]."""

    force: float
    amplitude: float = 0.0
    frequency: float = 0.5
    ramp: float = 0.0

    def __call__(self, t: float) -> float:
        w = 1.0 if self.ramp <= 0 else min(max(t / self.ramp, 0.0), 1.0)
        return w * (self.force + self.amplitude * np.sin(2 * np.pi * self.frequency * t))


@dataclass(frozen=True)
class SlidingReference:
    """Slotine-Li reference at grasp point 1, world axes.

    Attributes:
        error: ``e = [p_1 - p_1d; log3(R_1 R_1d^T)]`` [m; rad].
        nu_r: reference twist [m/s; rad/s].
        a_r: its time derivative along the measured motion [m/s^2; rad/s^2].
        s: ``nu_1 - nu_r`` [m/s; rad/s].
    """

    error: np.ndarray
    nu_r: np.ndarray
    a_r: np.ndarray
    s: np.ndarray


def sliding_reference(
    pose: pin.SE3,
    twist: np.ndarray,
    desired: pin.SE3,
    nu_d: np.ndarray,
    a_d: np.ndarray,
    lam: np.ndarray,
) -> SlidingReference:
    """``nu_r``, ``a_r`` and ``s`` of the Slotine-Li law (module docstring).

    ``s = 0`` gives ``e_p' = -lambda e_p`` and ``e_R' = -lambda_R e_R`` exactly (the left
    Jacobian of SO(3) maps ``e_R`` to itself).

    Args:
        pose, twist: measured hand-1 placement and twist ``[v; w]``, world axes.
        desired: desired hand-1 placement; ``nu_d``, ``a_d`` its twist and acceleration.
        lam: (6,) ``[lambda] * 3 + [lambda_R] * 3`` [1/s].
    """
    R_e = pose.rotation @ desired.rotation.T
    e = np.concatenate([pose.translation - desired.translation, pin.log3(R_e)])
    w, w_d = twist[3:], nu_d[3:]
    Rw_d = R_e @ w_d
    nu_r = np.concatenate([nu_d[:3] - lam[:3] * e[:3], Rw_d - lam[3:] * e[3:]])
    # d/dt log3(R_e) = Jlog3(R_e) R_e^T (w - R_e w_d): R_e turns at w - R_e w_d (world).
    e_R_dot = pin.Jlog3(R_e) @ (R_e.T @ (w - Rw_d))
    a_r = np.concatenate(
        [
            a_d[:3] - lam[:3] * (twist[:3] - nu_d[:3]),
            cross(w, Rw_d) + R_e @ a_d[3:] - lam[3:] * e_R_dot,
        ]
    )
    return SlidingReference(error=e, nu_r=nu_r, a_r=a_r, s=twist - nu_r)


def internal_error(
    wrenches: np.ndarray, P: np.ndarray, target: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(P F_c, P F_c - f_d)`` (12,) each: the measured internal wrench and its error.

    Args:
        wrenches: (2, 6) grasp wrenches ``F_c`` [N; N m], about each grasp point.
        P: (12, 12) :func:`~coop_qp.models.grasp.paper_projector` of the grasps.
        target: (12,) the desired internal wrench ``f_d`` (a squeeze).
    """
    internal = P @ np.asarray(wrenches, dtype=float).reshape(12)
    return internal, internal - target


@dataclass(frozen=True)
class AdaptiveCommand:
    """The object- and hand-level commands of one tick (world axes, for inspection).

    Attributes:
        reference: the Slotine-Li reference at grasp point 1.
        v: (6,) object command about grasp point 1 [N; N m].
        motion: (12,) ``[u_m1; u_m2]``, the minimum-norm split of ``v``.
        internal: (12,) ``u_f``, the internal-force command, in ``null(W)``.
    """

    reference: SlidingReference
    v: np.ndarray
    motion: np.ndarray
    internal: np.ndarray


class AdaptiveController(Controller):
    """Slotine-Li adaptive motion control with feedforward + PI internal-force control.

    Args:
        team: two arms, their grasps and the believed object (the initial estimate).
        trajectory: desired object motion.
        params: gains and bounds.
    """

    name = "adaptive"

    def __init__(
        self,
        team: Team,
        trajectory: Trajectory,
        params: AdaptiveParams | None = None,
    ) -> None:
        if team.n_arms != 2:
            raise ValueError(
                f"the adaptive controller is for two arms (paper, section 2), got {team.n_arms}."
            )
        self.team = team
        self.trajectory = trajectory
        self.params = p = params or AdaptiveParams()
        belief = team.object.inertial
        self.theta0 = belief.as_vector()
        self.support = estimate_support(p, team.object.size)
        self.metric = ConsistentProjection(p.gamma, p.gamma_length, self.support)
        self.Gamma = self.metric.gain
        self.lam = np.array([p.lam] * 3 + [p.lam_rot] * 3)
        self.K_D = np.array([p.kd] * 3 + [p.kd_rot] * 3)
        self.f_d = DesiredSqueeze(p.f_d, p.f_d_amplitude, p.f_d_frequency, p.f_d_ramp)
        self.grasp_point_1 = team.grasps[0].translation.copy()  # hand 1 in the object frame
        self.rates = [OperationalInertiaRate(a.model, a.ee_frame) for a in team.arms]
        self.q_posture = [a.home for a in team.arms]
        self.theta = self.theta0.copy()
        self.force_integral = np.zeros(12)
        self._t_prev: float | None = None
        self.last: AdaptiveCommand | None = None
        # The compiled tick where it covers this configuration (docs/performance.md).
        self.fast, self.fast_path_refusal = fast_adaptive_path(
            self, AdaptiveController, AdaptiveParams
        )
        self.fast_path: str | None = "adaptive" if self.fast is not None else None
        self.reference_ticks = 0  # ticks the readable code computed (the kernel declined)

    def reset(self, state: TeamState) -> None:
        self.q_posture = [np.array(q, dtype=float) for q in state.q]
        self.theta = self.theta0.copy()
        self.force_integral = np.zeros(12)
        self._t_prev = None

    def desired_hand(self, ref: Reference) -> tuple[pin.SE3, np.ndarray, np.ndarray]:
        """Hand 1's desired placement, twist and acceleration from the object reference."""
        _, nu_d, a_d = operational_reference(ref, self.grasp_point_1)
        return ref.pose * self.team.grasps[0], nu_d, a_d

    def compute(self, t: float, state: TeamState) -> ControlOutput:
        if self.fast is not None and self.fast.covers(self):
            done = self.fast.compute(t, state)
            if done is not None:
                out, c = done
                sr = SlidingReference(c.sr[0], c.sr[1], c.sr[2], c.sr[3])
                self.last = AdaptiveCommand(sr, c.sr[4], c.motion, c.u_f)
                return out
        self.reference_ticks += 1
        p = self.params
        team = self.team
        dt = 0.0 if self._t_prev is None else t - self._t_prev
        self._t_prev = t
        hands = team.hand_terms(state)
        effectors = [effector_terms(h, a.name) for h, a in zip(hands, team.arms, strict=True)]
        hand_1 = hands[0]
        obj = team.object_state(hand_1, 0)
        ref = self.trajectory(t)
        desired, nu_d, a_d = self.desired_hand(ref)
        sr = sliding_reference(hand_1.pose, hand_1.twist, desired, nu_d, a_d, self.lam)

        # Object level, at grasp point 1.
        points = team.grasp_points(hands)
        p_1, p_2 = points
        w = hand_1.twist[3:]
        Y = object_regressor(
            obj.pose.rotation, obj.pose.translation - p_1, hand_1.twist, sr.nu_r, sr.a_r
        )
        v = Y @ self.theta - self.K_D * sr.s
        if p.motion_split is MotionSplitRule.TORQUE_WEIGHTED:
            split = torque_weighted_split(
                v,
                p_1,
                p_2,
                (effectors[0].arm.J, effectors[1].arm.J),
                (team.arms[0].limits.torque, team.arms[1].limits.torque),
            )
        else:
            split = min_norm_split(v, p_1, p_2)

        # Internal wrench: feedforward + PI (4.3), from the (one tick old) wrist wrenches.
        f_d = self.f_d(t)
        P = two_arm_projector(p.internal_split, p_1, p_2)
        f_target = squeeze_wrench(p_1, p_2, f_d)
        correction = np.zeros(12)
        internal = np.full(12, np.nan)
        if state.grasp_wrenches is not None and p.force_control:
            internal, e_f = internal_error(state.grasp_wrenches, P, f_target)
            self.force_integral += e_f * dt
            correction = p.kf_p * e_f + p.kf_i * self.force_integral
        u_f = P @ (f_target - correction)

        # Hand level: each arm's own dynamics, then joint torques.
        T, _ = hand_maps(points, w)
        torques = []
        for i, (robot, e) in enumerate(zip(team.arms, effectors, strict=True)):
            r_i = points[i] - p_1
            nu_r_i = T[i] @ sr.nu_r
            a_r_i = T[i] @ sr.a_r
            a_r_i[:3] += cross(sr.nu_r[3:], cross(w, r_i))
            s_i = hands[i].twist - nu_r_i
            q, qd = state.q[i], state.qd[i]
            Lambda_dot = self.rates[i](q, qd, e)
            u_m = split.u_1 if i == 0 else split.u_2
            u_i = e.Lambda @ a_r_i + e.mu - 0.5 * Lambda_dot @ s_i + u_m + u_f[6 * i : 6 * i + 6]
            tau = e.arm.J.T @ u_i + e.arm.g
            if robot.is_redundant:
                tau0 = -p.null_damping * qd + p.posture_gain * (self.q_posture[i] - q)
                tau = tau + null_space_projector(e, e.Jbar) @ tau0
            qd_ref = reference_joint_velocity(e.arm.J, nu_r_i) if np.any(robot.friction) else None
            tau = tau + passive_compensation(robot, qd, qd_ref, p.friction_compensation)
            torques.append(tau)

        self.last = AdaptiveCommand(sr, v, split.stacked, u_f)

        # Adaptation, explicit Euler, after the torques used this tick's estimate. Where a
        # torque exceeds its limit the actuator clips it: the motion error then comes from
        # the clipping, not from theta_hat, and adapting on it drives the estimates away
        # (a 16 kg box estimated at 103 kg). Freezing the update is the standard remedy.
        ratio = max(
            float(np.max(np.abs(tau) / a.limits.torque))
            for tau, a in zip(torques, team.arms, strict=True)
        )
        frozen = p.freeze_when_saturated and ratio > 1.0
        if p.adaptation and dt > 0 and not frozen:
            self.theta = self.theta - self.Gamma @ (Y.T @ sr.s) * dt
            if p.projection:
                self.theta = self.metric.project(self.theta)

        m_hat, com_hat, _ = inertial_from_parameters(self.theta)
        info: dict[str, float | np.ndarray] = {
            "theta_hat": self.theta.copy(),
            "mass_hat": m_hat,
            "com_hat": com_hat,
            "hand_error": sr.error,
            "sliding": sr.s,
            "internal_wrench": internal,
            "f_d": f_d,
            "adaptation_frozen": float(frozen),
        }
        return ControlOutput(torques=tuple(torques), reference=ref, info=info)
