"""The adaptive controller's fast path: the tick after the Pinocchio calls in one compiled
kernel (:func:`coop_qp.controllers.adaptive_kernel.adaptive_tick`), then the reference's adaptation
step (the same lines, on the kernel's regressor and sliding twist).

:func:`fast_adaptive_refusal` says whether it covers a controller, and why not. It covers
exactly :class:`~coop_qp.controllers.adaptive.AdaptiveController` with exactly the
parameters of :data:`COVERED_PARAMS` (both motion splits, both internal splits, force
control on or off, adaptation, projection and freezing on or off), arms with 6 or more
joints, the kernels compiled. Anything else, and any tick where the kernel reports an edge
case, runs the readable reference code, which the tests compare this path with (torques
and estimates to 1e-9).
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple, Protocol

import numpy as np
import pinocchio as pin

from coop_qp.arms.friction import FRICTION_VELOCITY
from coop_qp.arms.operational import MAX_CONDITION
from coop_qp.controllers.adaptive_kernel import (
    MIN_NORM,
    NON_SQUEEZING,
    OK,
    PAPER,
    TORQUE_WEIGHTED,
    adaptive_tick,
)
from coop_qp.controllers.arm_buffers import ArmBuffers
from coop_qp.controllers.controller import ControlOutput
from coop_qp.kernels import JIT
from coop_qp.models.grasp import InternalSplit, MotionSplitRule
from coop_qp.models.rigid_object import GRAVITY
from coop_qp.models.team import TeamState

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

COVERED_PARAMS = frozenset(
    {
        "friction_compensation",
        "null_damping",
        "posture_gain",
        "lam",
        "lam_rot",
        "kd",
        "kd_rot",
        "adaptation",
        "gamma",
        "gamma_length",
        "projection",
        "mass_support",  # these three through the controller's ``metric`` (its projection)
        "support_semi_axes",
        "density_max",
        "f_d",
        "f_d_amplitude",
        "f_d_frequency",
        "f_d_ramp",
        "internal_split",
        "force_control",
        "kf_p",
        "kf_i",
        "motion_split",
        "freeze_when_saturated",
    }
)
"""The ``AdaptiveParams`` fields the kernel implements."""

_SPLITS = {MotionSplitRule.MIN_NORM: MIN_NORM, MotionSplitRule.TORQUE_WEIGHTED: TORQUE_WEIGHTED}
_INTERNAL = {InternalSplit.PAPER: PAPER, InternalSplit.NON_SQUEEZING: NON_SQUEEZING}


class AdaptiveController(Protocol):
    """What this path reads and updates of the controller (no import of it: the controller
    imports this module)."""

    team: Any
    trajectory: Any
    params: Any
    lam: np.ndarray
    K_D: np.ndarray
    Gamma: np.ndarray
    metric: Any
    f_d: Any
    rates: list
    q_posture: list[np.ndarray]
    theta: np.ndarray
    force_integral: np.ndarray
    _t_prev: float | None


class Intermediates(NamedTuple):
    """The tick's commands for :class:`~coop_qp.controllers.adaptive.AdaptiveCommand`:
    ``sr`` (5, 6) rows ``[e, nu_r, a_r, s, v]``, ``motion`` (12,), ``internal`` (12,) ``u_f``."""

    sr: np.ndarray
    motion: np.ndarray
    u_f: np.ndarray


def fast_adaptive_refusal(
    ctrl: AdaptiveController, controller_type: type, params_type: type
) -> str | None:
    """Why the fast path does not cover ``ctrl``, or None if it does (``controller_type``,
    ``params_type``: the classes the kernel implements; subclasses are not covered)."""
    if not JIT:
        return "the kernels are not compiled (numba missing or COOP_QP_NO_JIT=1)"
    if type(ctrl) is not controller_type:
        return f"a subclass ({type(ctrl).__name__})"
    params: Any = ctrl.params
    if type(params) is not params_type:
        return f"parameters of type {type(params).__name__}"
    extra = {f.name for f in dataclasses.fields(params_type)} - COVERED_PARAMS
    if extra:
        return f"parameters {sorted(extra)} are not covered"
    split, internal = getattr(params, "motion_split", None), getattr(params, "internal_split", None)
    if split not in _SPLITS or internal not in _INTERNAL:
        return f"motion split {split}, internal split {internal}"
    if ctrl.team.n_arms != 2:
        return f"{ctrl.team.n_arms} arms"
    for a in ctrl.team.arms:
        if a.nv < 6:
            return f"arm {a.name} has fewer than 6 joints"
    return None


class FastAdaptive:
    """One tick of a covered adaptive controller (:func:`fast_adaptive_refusal`).

    :meth:`compute` updates the controller's state (``theta``, the force integral, the time
    of the last tick) exactly as its reference ``compute`` does, or returns None before
    changing anything (the controller then runs its reference code).
    """

    def __init__(self, ctrl: AdaptiveController) -> None:
        self.ctrl = ctrl
        self.team, self.trajectory, self.params = ctrl.team, ctrl.trajectory, ctrl.params
        team = ctrl.team
        self.arms = arms = ArmBuffers(team.arms)
        N, m = arms.M.shape[:2]
        self.damping = arms.pad([a.damping for a in team.arms])
        self.friction = arms.pad([a.friction for a in team.arms])
        self.taubar = arms.pad([a.limits.torque for a in team.arms])
        self.taubar[self.taubar == 0.0] = 1.0  # padding only: never read for a real joint
        self.limits = [a.limits.torque for a in team.arms]
        self.grasp_inv0 = team.grasps[0].inverse()
        # Hand 1 in the object frame (AdaptiveController.desired_hand).
        self.grasp_1 = team.grasps[0].translation.copy()
        self.grasp_1_R = team.grasps[0].rotation.copy()
        self.ratio = np.zeros(1)
        self.gravity = np.array(GRAVITY, dtype=float)
        self.C = np.zeros((N, m, m))
        self.dJ = np.zeros((N, 6, m))
        self._rate_views = [(self.C[i, : a.nv, : a.nv], self.dJ[i, :, : a.nv])
                            for i, a in enumerate(team.arms)]  # fmt: skip
        self.tau = np.zeros((N, m))
        self.Y = np.zeros((6, 10))
        self.sr = np.zeros((5, 6))
        self.motion = np.zeros((2, 12))
        self.internal = np.zeros(12)
        self.integral = np.zeros(12)
        self.no_wrenches = np.zeros((2, 6))
        self._warm_up()

    def covers(self, ctrl: AdaptiveController) -> bool:
        """True while ``ctrl`` still has the objects this path was built for."""
        return (
            ctrl.params is self.params
            and ctrl.team is self.team
            and ctrl.trajectory is self.trajectory
        )

    def _warm_up(self) -> None:
        """Load (or compile) the kernel now, at assembly, not in the first control tick."""
        a = self.arms
        for i, n in enumerate(a.dofs_list):
            a.M[i, :n, :n] = np.eye(n)
            a.J[i, :6, :6] = np.eye(6)
        a.t[1, 0] = 1.0
        eye, z3, z6 = np.eye(3), np.zeros(3), np.zeros(6)
        self._kernel(eye, z3, eye, z3, z6, z6, eye, z3, eye, 0.0, None, 0.0)

    def _kernel(self, R_obj: np.ndarray, t_obj: np.ndarray, Rd: np.ndarray, td: np.ndarray,
                twd: np.ndarray, accd: np.ndarray, R_e: np.ndarray, log_R_e: np.ndarray,
                Jlog_R_e: np.ndarray, f_d: float, wrenches: np.ndarray | None,
                dt: float) -> int:  # fmt: skip
        ctrl, p = self.ctrl, self.params
        measured = wrenches is not None and bool(p.force_control)
        w = np.asarray(wrenches, dtype=float) if measured else self.no_wrenches
        a = self.arms
        return int(
            adaptive_tick(
                a.dofs, a.M, a.nle, a.g, a.J, a.Jdot, a.twist, a.t, self.C, self.dJ, a.q, a.qd,
                a.posture, self.damping, self.friction, self.taubar, R_obj, t_obj, Rd, td, twd,
                accd, self.grasp_1, R_e, log_R_e, Jlog_R_e,
                np.asarray(ctrl.lam, dtype=float), np.asarray(ctrl.K_D, dtype=float),
                np.asarray(ctrl.theta, dtype=float), self.gravity,
                _SPLITS[p.motion_split], _INTERNAL[p.internal_split], float(f_d), w, measured,
                np.asarray(ctrl.force_integral, dtype=float), float(dt), float(p.kf_p),
                float(p.kf_i), float(p.null_damping), float(p.posture_gain),
                bool(p.friction_compensation), FRICTION_VELOCITY, MAX_CONDITION, self.tau,
                self.Y, self.sr, self.motion, self.internal, self.integral, self.ratio,
            )
        )  # fmt: skip

    def compute(self, t: float, state: TeamState) -> tuple[ControlOutput, Intermediates] | None:
        """The controller's output at ``t`` [s], or None (run the reference; nothing changed)."""
        ctrl, p = self.ctrl, self.params
        if len(state.q) != 2 or len(state.qd) != 2:
            return None
        dt = 0.0 if ctrl._t_prev is None else t - ctrl._t_prev
        hands = self.arms.load(state.q, state.qd, ctrl.q_posture)
        if hands is None:
            return None
        a = self.arms
        for (C, dJ), rate, q, qd in zip(self._rate_views, ctrl.rates, a.q, a.qd, strict=True):
            q, qd = q[: C.shape[0]], qd[: C.shape[0]]  # this arm's joints
            C[...] = pin.computeCoriolisMatrix(rate.model, rate.data, q, qd)
            pin.computeJointJacobiansTimeVariation(rate.model, rate.data, q, qd)
            pin.updateFramePlacement(rate.model, rate.data, rate.frame)
            dJ[...] = pin.getFrameJacobianTimeVariation(rate.model, rate.data, rate.frame, _LWA)
        oMf0 = hands[0]
        obj = oMf0 * self.grasp_inv0
        ref = self.trajectory(t)
        Rd = ref.pose.rotation
        R_e = oMf0.rotation @ (Rd @ self.grasp_1_R).T  # R_1 R_1d^T (desired_hand)
        f_d = ctrl.f_d(t)
        # Rotations as C-ordered arrays (Pinocchio's are Fortran-ordered: another signature).
        c = np.ascontiguousarray
        status = self._kernel(c(obj.rotation), obj.translation, c(Rd), ref.pose.translation,
                              ref.twist, ref.acceleration, c(R_e), pin.log3(R_e),
                              c(pin.Jlog3(R_e)), f_d, state.grasp_wrenches, dt)  # fmt: skip
        if status != OK:
            return None
        # Commit the state the reference would have changed by now.
        ctrl._t_prev = t
        ctrl.force_integral[:] = self.integral
        torques = tuple(self.tau[i, :n].copy() for i, n in enumerate(self.arms.dofs_list))
        sr = self.sr.copy()
        Y = self.Y

        # The adaptation, as in the reference (explicit Euler, frozen when saturated).
        ratio = float(self.ratio[0])  # max_ij |tau_ij| / taubar_ij, from the kernel
        frozen = p.freeze_when_saturated and ratio > 1.0
        if p.adaptation and dt > 0 and not frozen:
            ctrl.theta = ctrl.theta - ctrl.Gamma @ (Y.T @ sr[3]) * dt
            if p.projection:
                ctrl.theta = ctrl.metric.project(ctrl.theta)
        theta = ctrl.theta  # mass and centre of mass as inertial_from_parameters gives them
        m_hat = float(theta[0])
        com_hat = theta[1:4] / m_hat if m_hat != 0 else np.zeros(3)
        info: dict[str, float | np.ndarray] = {
            "theta_hat": ctrl.theta.copy(),
            "mass_hat": m_hat,
            "com_hat": com_hat,
            "hand_error": sr[0].copy(),
            "sliding": sr[3].copy(),
            "internal_wrench": self.internal.copy(),
            "f_d": f_d,
            "adaptation_frozen": float(frozen),
        }
        out = ControlOutput(torques=torques, reference=ref, info=info)
        return out, Intermediates(sr, self.motion[0].copy(), self.motion[1].copy())


def fast_adaptive_path(
    ctrl: AdaptiveController, controller_type: type, params_type: type
) -> tuple[FastAdaptive | None, str | None]:
    """``(FastAdaptive, None)`` where the fast path covers ``ctrl``, else ``(None, why)``."""
    why = fast_adaptive_refusal(ctrl, controller_type, params_type)
    return (FastAdaptive(ctrl), None) if why is None else (None, why)
