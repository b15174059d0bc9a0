"""The QP controller's compiled path: the weighted QP of one tick filled into preallocated
arrays by :func:`coop_qp.qp.cooperative.blocks.build_weighted` (numba when present), solved by
the same checked, relaxing solver, decoded by a compiled block.

:func:`fast_qp_path_refusal` says whether it covers a controller's configuration, and why
not. It covers the weighted variant (``qp``) with eliminated torques, welds and friction
pads (cone rows, centring cost), the wrench feedback, dry friction compensated feed-forward;
not a desired squeeze, explicit torques, the minimax variant or an arm of fewer than 6
joints. Anything else runs the readable builder
(:func:`coop_qp.qp.cooperative.formulation.build_problem`), which the tests compare this
path with (matrices to 1e-12, torques to 1e-8 of the limits).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from coop_qp.arms.friction import FRICTION_VELOCITY
from coop_qp.controllers.arm_buffers import ArmBuffers
from coop_qp.kernels import JIT
from coop_qp.models.contact import ContactPad
from coop_qp.models.rigid_object import GRAVITY
from coop_qp.models.team import Team, TeamState
from coop_qp.models.trajectory import Reference, Trajectory
from coop_qp.qp.cooperative import blocks
from coop_qp.qp.cooperative.blocks import (
    ArmArrays,
    Internal,
    ObjectArrays,
    Pads,
    QPArrays,
    Target,
    Weights,
)
from coop_qp.qp.cooperative.constraints import G0, internal_scales
from coop_qp.qp.cooperative.formulation import FormulationSettings, Variant
from coop_qp.qp.cooperative.layout import Layout
from coop_qp.qp.problem import INF, Block, Priority, QPProblem, kkt_residuals

PATH_NAME = "qp_blocks"  # the compiled path's name in the run's metrics (fast_path)


def fast_qp_path_refusal(team: Team, settings: FormulationSettings, layout: Layout) -> str | None:
    """Why the compiled path does not cover this configuration, or None if it does."""
    if not JIT:
        return "the kernels are not compiled (numba missing or COOP_QP_NO_JIT=1)"
    if settings.variant is not Variant.WEIGHTED:
        return f"variant {settings.variant.value}"
    if layout.explicit:
        return "explicit torques"
    if settings.squeeze is not None:
        return "a desired squeeze"
    for a in team.arms:
        if a.nv < 6:
            return f"arm {a.name} has fewer than 6 joints"
    return None


def compiled_entry(fn: Callable[..., Any], *args: object) -> Callable[..., Any]:
    """The compiled overload of the :func:`~coop_qp.kernels.jit` function ``fn`` for the
    types of ``args`` (compiled now if need be), to be called on arguments of exactly those
    types: it skips numba's type dispatch of every call, about 10 us for the records
    here (a NamedTuple's type is resolved in Python). ``fn`` itself when not compiled."""
    if not JIT:
        return fn
    from numba import typeof

    fn.compile(tuple(typeof(a) for a in args))  # type: ignore[attr-defined]
    return fn.overloads[tuple(typeof(a) for a in args)].entry_point  # type: ignore[attr-defined,no-any-return]


def _pads(pads: Sequence[ContactPad | None], settings: FormulationSettings) -> Pads:
    """The pads' record (empty arrays with welds)."""
    arm, cones, lengths = [], [], []
    for i, pad in enumerate(pads):
        if pad is None:
            continue
        H = pad.cone().copy()
        H[:, 2] += settings.cones.margin  # a_k . w - (1 - m) f_z <= 0
        arm.append(i)
        cones.append(H)
        lengths.append([pad.half_y, pad.half_x, pad.pyramid_friction * (pad.half_x + pad.half_y)])
    return Pads(
        arm=np.array(arm, dtype=np.int64),
        cones=np.array(cones, dtype=float).reshape(len(arm), 16, 6),
        lengths=np.array(lengths, dtype=float).reshape(len(arm), 3),
        min_force=float(settings.cones.min_force),
        max_force=float(settings.cones.max_force),
        centring=float(settings.pad_centring),
    )


class FastQP:
    """Builds one tick's :class:`QPProblem` (and decodes its solution) from the state.

    Args:
        team: arms, grasps and the believed object.
        trajectory: desired object motion.
        settings: the formulation (must be covered: :func:`fast_qp_path_refusal`).
        layout: the variables' slices.
        gains: ``(point, Kp, Kd)``: operational point in the object frame [m], (6,) object
            tracking gains [1/s^2], [1/s].
        internal: ``(internal_body, internal_rows)``: the internal-wrench projector in the
            object frame and its bounded rows.
        friction_compensation: compensate the arms' dry friction feed-forward.
    """

    def __init__(
        self,
        team: Team,
        trajectory: Trajectory,
        settings: FormulationSettings,
        layout: Layout,
        gains: tuple[np.ndarray, np.ndarray, np.ndarray],
        internal: tuple[np.ndarray, np.ndarray],
        friction_compensation: bool = True,
    ) -> None:
        self.team = team
        self.trajectory = trajectory
        N = team.n_arms
        self.buffers = buf = ArmBuffers(team.arms, every_twist=False)
        point, Kp, Kd = gains
        arms = team.arms
        taubar = buf.pad([a.limits.torque for a in arms])
        taubar[taubar == 0.0] = 1.0  # padding only: never read for a real joint
        friction = buf.pad([a.friction if friction_compensation else 0 * a.friction for a in arms])
        self.arms = ArmArrays(
            dofs=buf.dofs, M=buf.M, nle=buf.nle, J=buf.J, Jdot=buf.Jdot, R=buf.R, t=buf.t,
            twist=buf.twist, q=buf.q, qd=buf.qd, posture=buf.posture, taubar=taubar,
            vmax=buf.pad([a.limits.velocity for a in arms]),
            qlo=buf.pad([a.limits.position_lower for a in arms]),
            qhi=buf.pad([a.limits.position_upper for a in arms]),
            damping=buf.pad([a.damping for a in arms]), friction=friction,
        )  # fmt: skip
        inertial = team.object.inertial
        self._R = np.eye(3)
        self._t = np.zeros(3)
        self.object = ObjectArrays(
            R=self._R, t=self._t, point=np.array(point, dtype=float),
            com=np.array(inertial.com, dtype=float),
            inertia=np.array(inertial.inertia, dtype=float),
            gravity=np.array(GRAVITY, dtype=float), mass=float(inertial.mass), g0=G0,
        )  # fmt: skip
        self.target = Target(
            R=np.eye(3), t=np.zeros(3), twist=np.zeros(6), acceleration=np.zeros(6),
            rot_error=np.zeros(3), Kp=np.array(Kp, dtype=float), Kd=np.array(Kd, dtype=float),
        )  # fmt: skip
        self.grasp_inv0 = team.grasps[0].inverse()
        body, rows = internal
        bounded = settings.internal_force is not None and settings.internal_moment is not None
        force = settings.internal_force if settings.internal_force is not None else 1.0
        moment = settings.internal_moment if settings.internal_moment is not None else 1.0
        self.offset = np.zeros(6 * N)
        self.internal = Internal(
            P_body=np.ascontiguousarray(body, dtype=float),
            keep=np.array(rows, dtype=np.int64) if bounded else np.zeros(0, dtype=np.int64),
            scales=internal_scales(N, force, moment),
            offset=self.offset,
        )
        self.pads = _pads(settings.pads or (None,) * N, settings)
        w = settings.weights
        horizon = settings.joint_limit_horizon
        self.weights = Weights(
            tracking=np.array(w.tracking, dtype=float), effort=float(w.effort),
            posture=float(w.posture), posture_kp=float(w.posture_kp),
            posture_kd=float(w.posture_kd), regularization=float(w.regularization),
            horizon=float(horizon) if horizon is not None else 0.0,
            friction_velocity=FRICTION_VELOCITY,
        )  # fmt: skip
        n, nJ = layout.n, layout.n_joints
        n_eq = 6 * N + 6
        nk, n_cone = self.internal.keep.size, 17 * self.pads.arm.size
        n_jl = nJ if self.weights.horizon > 0 else 0
        n_in = nJ + nk + n_jl + n_cone
        self.qp = QPArrays(
            H=np.zeros((n, n)), g=np.zeros(n), A=np.zeros((n_eq, n)), b=np.zeros(n_eq),
            C=np.zeros((n_in, n)), l=np.zeros(n_in), u=np.zeros(n_in),
            bias=np.zeros(buf.q.shape), P=np.zeros((6 * N, 6 * N)), a_star=np.zeros(6),
        )  # fmt: skip
        self.lb = np.full(n, -INF)  # no box: shared read-only by every problem
        self.ub = np.full(n, INF)
        self.lb.flags.writeable = False
        self.ub.flags.writeable = False
        self.tau = np.zeros(buf.q.shape)
        self.internal_wrench = np.zeros((N, 6))
        self.eq_blocks = (
            Block("rigid_grasps", 0, 6 * N),
            Block("object_dynamics", 6 * N, n_eq),
        )
        in_blocks = [Block("torque_limits", 0, nJ)]
        k = nJ
        if nk:
            in_blocks.append(Block("internal_wrench", k, k + nk, Priority.INTERNAL_WRENCH))
            k += nk
        if n_jl:
            in_blocks.append(Block("joint_limits", k, k + n_jl, Priority.JOINT_LIMITS))
            k += n_jl
        if n_cone:
            in_blocks.append(Block("friction_cones", k, k + n_cone, Priority.FRICTION_CONE))
        self.in_blocks = tuple(in_blocks)
        self.variables = layout.blocks
        q = self.qp
        # The problem over the arrays above, rewritten in place by every :meth:`problem`
        # (the solvers copy what they keep); :meth:`snapshot` is a copy to keep.
        self.live = QPProblem(
            H=q.H, g=q.g, A=q.A, b=q.b, C=q.C, l=q.l, u=q.u, lb=self.lb, ub=self.ub,
            eq_blocks=self.eq_blocks, in_blocks=self.in_blocks, variables=self.variables,
        )  # fmt: skip
        self._warm_up()

    def _warm_up(self) -> None:
        """Load (or compile) the blocks now, at assembly, not in the first control tick."""
        a = self.buffers
        for i, n in enumerate(a.dofs_list):
            a.M[i, :n, :n] = np.eye(n)
            a.J[i, :, :n] = np.eye(6, n)
        args = (self.arms, self.object, self.target, self.weights, self.internal, self.pads)
        self._build = compiled_entry(blocks.build_weighted, *args, self.qp)
        self._build(*args, self.qp)
        x = np.zeros(self.qp.H.shape[0])
        self._decode = compiled_entry(
            blocks.decode_torques, self.arms, self.qp, x, self.tau, self.internal_wrench
        )
        self.decode(x)
        n = self.qp.g.size
        kkt_residuals(self.live, np.zeros(n), np.zeros(self.qp.b.size),
                      np.zeros(self.qp.l.size), np.zeros(n))  # fmt: skip

    def problem(
        self,
        t: float,
        state: TeamState,
        q_posture: Sequence[np.ndarray],
        offset: np.ndarray | None = None,
    ) -> Reference | None:
        """Fill the QP arrays (:attr:`live`) for time ``t`` [s], ``state`` and the wrench
        offset (6N,) [N; N m] (None: 0); returns the reference used, or None for a state of
        the wrong shape or not finite (the readable builder then runs, and raises its clear
        error)."""
        hands = self.buffers.load(state.q, state.qd, q_posture)
        if hands is None:
            return None
        pose = hands[0] * self.grasp_inv0
        self._R[...] = pose.rotation
        self._t[...] = pose.translation
        if offset is None:
            self.offset[:] = 0.0
        else:
            self.offset[:] = offset
        ref = self.trajectory(t)
        target = self.target
        target.R[...] = ref.pose.rotation
        target.t[...] = ref.pose.translation
        target.twist[...] = ref.twist
        target.acceleration[...] = ref.acceleration
        target.rot_error[...] = pin.log3(ref.pose.rotation @ pose.rotation.T)
        ok = self._build(
            self.arms, self.object, target, self.weights, self.internal, self.pads, self.qp
        )
        return ref if ok else None

    def snapshot(self) -> QPProblem:
        """The last :meth:`problem` as a :class:`QPProblem` that owns its arrays (copies: for
        a recorder, which keeps it; :attr:`live` is rewritten every tick)."""
        q = self.qp
        return QPProblem(
            H=q.H.copy(), g=q.g.copy(), A=q.A.copy(), b=q.b.copy(), C=q.C.copy(),
            l=q.l.copy(), u=q.u.copy(), lb=self.lb, ub=self.ub, eq_blocks=self.eq_blocks,
            in_blocks=self.in_blocks, variables=self.variables,
        )  # fmt: skip

    def decode(self, x: np.ndarray) -> tuple[tuple[np.ndarray, ...], np.ndarray, float]:
        """Clipped torques per arm [N m], the internal wrench (N, 6) [N; N m] and the peak
        ``|tau|/taubar`` of a solution ``x``."""
        x = np.ascontiguousarray(x, dtype=float)  # the compiled entry's exact type
        peak = self._decode(self.arms, self.qp, x, self.tau, self.internal_wrench)
        torques = tuple(self.tau[i, :n].copy() for i, n in enumerate(self.buffers.dofs_list))
        return torques, self.internal_wrench.copy(), float(peak)

    def fallback_base(self) -> tuple[np.ndarray, ...]:
        """Gravity plus compensation torques of the last state [N m] (nothing solved yet):
        ``g + bias - nle``, the bias holding the compensation."""
        a, bias = self.buffers, self.qp.bias
        return tuple(a.g[i, :n] + bias[i, :n] - a.nle[i, :n] for i, n in enumerate(a.dofs_list))
