"""The augmented-object controller's fast path: the whole tick after the Pinocchio calls
(object law, effector terms, closed-form allocation, joint torques) in one compiled kernel
over preallocated arrays (:func:`coop_qp.kernels.augmented.augmented_tick`).

:func:`fast_augmented_refusal` says whether it covers a controller, and why not. It covers:

* exactly :class:`~coop_qp.controllers.augmented_object.AugmentedObjectController` (no
  subclass) with exactly the parameters it knows (:data:`COVERED_PARAMS`; a parameter added
  later is not covered until the kernel learns it);
* the allocators ``alpha``, ``equal``, ``alpha_load``, ``non_squeezing``, ``min_torque``
  and ``pinv`` (exact classes, their current options);
* arms with 6 or more joints (dry friction compensated with ``qd_ref`` the least-norm
  ``J^T (J J^T)^-1 nu_d``, equal to the reference's ``lstsq`` for a full-rank ``J``);
* the kernels compiled (:data:`coop_qp.kernels.JIT`).

Anything else, and any tick where the kernel reports an edge case (a singular
``J A^-1 J^T``, a zero effort ratio, non-finite joint states), runs the readable reference
code, which the tests compare this path with (torques to 1e-9).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Protocol

import numpy as np
import pinocchio as pin

from coop_qp.allocators.alpha import AlphaAllocator
from coop_qp.allocators.alpha_load import AlphaLoadAllocator
from coop_qp.allocators.equal import EqualAllocator
from coop_qp.allocators.min_torque import MinTorqueAllocator
from coop_qp.allocators.non_squeezing import NonSqueezingAllocator
from coop_qp.allocators.pinv import PinvAllocator
from coop_qp.arms.friction import FRICTION_VELOCITY
from coop_qp.arms.operational import MAX_CONDITION
from coop_qp.controllers.arm_buffers import ArmBuffers
from coop_qp.controllers.controller import ControlOutput
from coop_qp.kernels import JIT
from coop_qp.kernels.augmented import (
    ALPHA,
    ALPHA_LOAD,
    EQUAL,
    MIN_TORQUE,
    NON_SQUEEZING,
    OK,
    PINV,
    augmented_tick,
)
from coop_qp.models.rigid_object import GRAVITY
from coop_qp.models.team import TeamState


class AugmentedObjectController(Protocol):
    """What this path reads of the controller (no import of it: the controller imports
    this module)."""

    team: Any
    trajectory: Any
    allocator: Any
    params: Any
    point: np.ndarray
    Kp: np.ndarray
    Kd: np.ndarray
    q_posture: list[np.ndarray]
    integral: Any  # ObjectIntegral: bias() before the tick, update(t, e, saturated) after


ALLOCATORS: dict[type, tuple[int, frozenset[str]]] = {
    AlphaAllocator: (ALPHA, frozenset()),
    EqualAllocator: (EQUAL, frozenset()),
    AlphaLoadAllocator: (ALPHA_LOAD, frozenset()),
    NonSqueezingAllocator: (NON_SQUEEZING, frozenset()),
    MinTorqueAllocator: (MIN_TORQUE, frozenset()),
    PinvAllocator: (PINV, frozenset({"length_unit"})),
}
"""Covered allocator classes: kernel code and the instance attributes (options) it reads."""

COVERED_PARAMS = frozenset(
    {
        "friction_compensation",
        "kp",
        "kd",
        "kp_rot",
        "kd_rot",
        "operational_point",  # read through the controller's ``point``
        "null_damping",
        "posture_gain",
        "pool_arm_gravity",
        "ki",  # these three through the controller's ``integral`` (ObjectIntegral)
        "ki_rot",
        "integral_max",
    }
)
"""The ``AugmentedObjectParams`` fields the kernel implements."""

WELD_ONLY_PARAMS = frozenset({"squeeze", "squeeze_ki"})
"""Fields that act only on friction grasps (the contact squeeze): covered on weld grasps."""


def fast_augmented_refusal(
    ctrl: AugmentedObjectController, controller_type: type, params_type: type
) -> str | None:
    """Why the fast path does not cover ``ctrl``, or None if it does; ``controller_type``
    and ``params_type`` are the classes the kernel implements (``AugmentedObjectController``,
    ``AugmentedObjectParams``): a subclass of either is not covered."""
    if not JIT:
        return "the kernels are not compiled (numba missing or COOP_QP_NO_JIT=1)"
    if type(ctrl) is not controller_type:
        return f"a subclass ({type(ctrl).__name__})"
    params: Any = ctrl.params
    if type(params) is not params_type:
        return f"parameters of type {type(params).__name__}"
    if ctrl.team.has_contacts:
        return "friction grasps (the contact squeeze and its PI loop)"
    names = {f.name for f in dataclasses.fields(params_type)}  # params is exactly that type
    extra = names - COVERED_PARAMS - WELD_ONLY_PARAMS
    if extra:
        return f"parameters {sorted(extra)} are not covered"
    entry = ALLOCATORS.get(type(ctrl.allocator))
    if entry is None:
        return f"allocator {ctrl.allocator.name!r} ({type(ctrl.allocator).__name__})"
    options = set(vars(ctrl.allocator)) - entry[1]
    if options:
        return f"allocator options {sorted(options)} are not covered"
    for a in ctrl.team.arms:
        if a.nv < 6:
            return f"arm {a.name} has fewer than 6 joints"
    return None


class FastAugmented:
    """One tick of a covered :class:`AugmentedObjectController` (:func:`fast_augmented_refusal`).

    :meth:`compute` returns None on a tick the kernel does not cover (the controller then
    runs its reference code); :meth:`covers` is False once the controller's team,
    trajectory, allocator or parameters are replaced by other objects.
    """

    def __init__(self, ctrl: AugmentedObjectController) -> None:
        self.ctrl = ctrl
        self.team, self.trajectory = ctrl.team, ctrl.trajectory
        self.allocator, self.params = ctrl.allocator, ctrl.params
        self.code = ALLOCATORS[type(ctrl.allocator)][0]
        self.length_unit = float(getattr(ctrl.allocator, "length_unit", 1.0))
        self.with_alpha = self.code in (ALPHA, EQUAL, ALPHA_LOAD)
        team = ctrl.team
        self.arms = arms = ArmBuffers(team.arms)
        self.damping = arms.pad([a.damping for a in team.arms])
        self.friction = arms.pad([a.friction for a in team.arms])
        self.taubar = arms.pad([a.limits.torque for a in team.arms])
        self.taubar[self.taubar == 0.0] = 1.0  # padding only: never read for a real joint
        inv = [g.inverse() for g in team.grasps]
        self.grasp_inv_R = np.array([g.rotation for g in inv])
        self.grasp_inv_t = np.array([g.translation for g in inv])
        self.grasp_inv0 = inv[0]
        self.gravity = np.array(GRAVITY, dtype=float)
        self.tau = np.zeros(arms.q.shape)
        self.F_o = np.zeros(6)
        self.alpha = np.zeros(team.n_arms)
        self.error = np.zeros(6)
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
        """Load (or compile) the kernel now, at assembly, not in the first control tick."""
        for i, n in enumerate(self.arms.dofs_list):
            self.arms.M[i, :n, :n] = np.eye(n)
        self.arms.R[:] = np.eye(3)
        self._kernel(np.eye(3), np.zeros(3), np.eye(3), np.zeros(3), np.zeros(6), np.zeros(6),
                     np.zeros(3), np.zeros(6))  # fmt: skip

    def _kernel(
        self,
        R: np.ndarray,
        t_obj: np.ndarray,
        Rd: np.ndarray,
        td: np.ndarray,
        twd: np.ndarray,
        accd: np.ndarray,
        rot_error: np.ndarray,
        bias: np.ndarray,
    ) -> int:
        ctrl, p = self.ctrl, self.params
        obj = ctrl.team.object.inertial
        a = self.arms
        return int(
            augmented_tick(
                a.dofs, a.M, a.nle, a.g, a.J, a.Jdot, a.twist, a.R, a.t, a.q, a.qd, a.posture,
                self.damping, self.friction, self.taubar,
                self.grasp_inv_R, self.grasp_inv_t, R, t_obj,
                np.asarray(ctrl.point, dtype=float), float(obj.mass), obj.com, obj.inertia,
                self.gravity, Rd, td, twd, accd, rot_error, bias,
                np.asarray(ctrl.Kp, dtype=float), np.asarray(ctrl.Kd, dtype=float),
                float(p.null_damping), float(p.posture_gain), bool(p.pool_arm_gravity),
                bool(p.friction_compensation), FRICTION_VELOCITY,
                self.code, self.length_unit, MAX_CONDITION, self.tau, self.F_o, self.alpha,
                self.error,
            )
        )  # fmt: skip

    def compute(self, t: float, state: TeamState) -> ControlOutput | None:
        """The controller's output at ``t`` [s] for ``state``, or None (run the reference)."""
        hands = self.arms.load(state.q, state.qd, self.ctrl.q_posture)
        if hands is None:
            return None
        pose = hands[0] * self.grasp_inv0
        ref = self.trajectory(t)
        R = pose.rotation
        rot_error = pin.log3(ref.pose.rotation @ R.T)
        # Rotations as C-ordered arrays (Pinocchio's are Fortran-ordered: another signature).
        c = np.ascontiguousarray
        status = self._kernel(c(R), pose.translation, c(ref.pose.rotation),
                              ref.pose.translation, ref.twist, ref.acceleration,
                              rot_error, self.ctrl.integral.bias())  # fmt: skip
        if status != OK:
            return None
        saturated = bool(np.any(np.abs(self.tau) > self.taubar))  # padding: 0 against 1
        self.ctrl.integral.update(t, self.error, saturated)
        torques = tuple(self.tau[i, :n].copy() for i, n in enumerate(self.arms.dofs_list))
        info: dict[str, float | np.ndarray] = {"F_o": self.F_o.copy()}
        if self.with_alpha:
            info["alpha"] = self.alpha.copy()
        return ControlOutput(torques=torques, reference=ref, info=info)


def fast_augmented_path(
    ctrl: AugmentedObjectController, controller_type: type, params_type: type
) -> tuple[FastAugmented | None, str | None]:
    """``(FastAugmented, None)`` where the fast path covers ``ctrl``
    (:func:`fast_augmented_refusal`), else ``(None, why)``."""
    why = fast_augmented_refusal(ctrl, controller_type, params_type)
    return (FastAugmented(ctrl), None) if why is None else (None, why)
