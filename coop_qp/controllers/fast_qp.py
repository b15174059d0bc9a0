"""The QP controller's fast path: the same QP, built by one compiled kernel into
preallocated arrays (:func:`coop_qp.kernels.qp_build.build_qp`), solved by the same checked,
relaxing solver, decoded by a compiled kernel.

:func:`fast_qp_path` says whether it covers a controller's configuration, and why not:

* the weighted variant (``qp``) with eliminated torques, no desired squeeze;
* every arm without dry friction to compensate (the feed-forward ``qd_ref`` needs a
  least-squares solve the kernel does not do) and with a full-rank 6-row hand Jacobian;
* the kernels compiled (:data:`coop_qp.kernels.JIT`).

Anything else runs the readable reference code (``QPController``'s own methods), which
the tests compare this path with (matrices to 1e-12, torques to 1e-9).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from coop_qp.controllers.arm_buffers import ArmBuffers
from coop_qp.kernels import JIT
from coop_qp.kernels.qp_build import build_qp, decode_torques
from coop_qp.models.rigid_object import GRAVITY
from coop_qp.models.team import Team, TeamState
from coop_qp.models.trajectory import Reference, Trajectory
from coop_qp.qp.cooperative.constraints import G0, internal_scales
from coop_qp.qp.cooperative.formulation import FormulationSettings, Variant
from coop_qp.qp.cooperative.layout import Layout
from coop_qp.qp.problem import INF, Block, Priority, QPProblem, kkt_residuals


def fast_qp_path_refusal(team: Team, settings: FormulationSettings, layout: Layout) -> str | None:
    """Why the fast path does not cover this configuration, or None if it does."""
    if not JIT:
        return "the kernels are not compiled (numba missing or COOP_QP_NO_JIT=1)"
    if settings.variant is not Variant.WEIGHTED:
        return f"variant {settings.variant.value}"
    if layout.explicit:
        return "explicit torques"
    if settings.squeeze is not None:
        return "a desired squeeze"
    for a in team.arms:
        if np.any(a.friction):
            return f"arm {a.name} has dry friction to compensate"
        if a.nv < 6:
            return f"arm {a.name} has fewer than 6 joints"
    return None


class FastQP:
    """Builds one tick's :class:`QPProblem` (and decodes its solution) from the state.

    Args:
        team: arms, grasps and the believed object.
        trajectory: desired object motion.
        settings: the formulation (must be covered: :func:`fast_qp_path_refusal`).
        layout: the variables' slices.
        point: operational point in the object frame [m].
        Kp, Kd: (6,) object tracking gains [1/s^2], [1/s].
        internal_body: the internal-wrench projector in the object frame.
        internal_rows: its bounded rows.
    """

    def __init__(
        self,
        team: Team,
        trajectory: Trajectory,
        settings: FormulationSettings,
        layout: Layout,
        point: np.ndarray,
        Kp: np.ndarray,
        Kd: np.ndarray,
        internal_body: np.ndarray,
        internal_rows: np.ndarray,
    ) -> None:
        self.team = team
        self.trajectory = trajectory
        N = team.n_arms
        self.arms = buf = ArmBuffers(team.arms, every_twist=False)
        self.point = np.array(point, dtype=float)
        self.Kp, self.Kd = np.array(Kp, dtype=float), np.array(Kd, dtype=float)
        obj = team.object.inertial
        self.mass = float(obj.mass)
        self.com = np.array(obj.com, dtype=float)
        self.inertia = np.array(obj.inertia, dtype=float)
        self.gravity = np.array(GRAVITY, dtype=float)
        self.grasp_inv0 = team.grasps[0].inverse()
        self.P_body = np.ascontiguousarray(internal_body, dtype=float)
        bounded = settings.internal_force is not None and settings.internal_moment is not None
        self.keep = (
            np.array(internal_rows, dtype=np.int64) if bounded else np.zeros(0, dtype=np.int64)
        )
        force = settings.internal_force if settings.internal_force is not None else 1.0
        moment = settings.internal_moment if settings.internal_moment is not None else 1.0
        self.bound_scales = internal_scales(N, force, moment)
        self.horizon = (
            float(settings.joint_limit_horizon) if settings.joint_limit_horizon is not None else 0.0
        )
        w = settings.weights
        self.w = (np.array(w.tracking, dtype=float), w.effort, w.posture)
        self.posture_gains = (w.posture_kp, w.posture_kd, w.regularization)

        arms = team.arms
        self.damping = buf.pad([a.damping for a in arms])
        self.taubar = buf.pad([a.limits.torque for a in arms])
        self.taubar[self.taubar == 0.0] = 1.0  # padding only: never read for a real joint
        self.vmax = buf.pad([a.limits.velocity for a in arms])
        self.qlo = buf.pad([a.limits.position_lower for a in arms])
        self.qhi = buf.pad([a.limits.position_upper for a in arms])
        n, nJ = layout.n, layout.n_joints
        n_eq = 6 * N + 6
        n_in = nJ + self.keep.size + (nJ if self.horizon > 0 else 0)
        self.H = np.zeros((n, n))
        self.g = np.zeros(n)
        self.A = np.zeros((n_eq, n))
        self.b = np.zeros(n_eq)
        self.C = np.zeros((n_in, n))
        self.l = np.zeros(n_in)
        self.u = np.zeros(n_in)
        self.lb = np.full(n, -INF)  # no box: shared read-only by every problem
        self.ub = np.full(n, INF)
        self.lb.flags.writeable = False
        self.ub.flags.writeable = False
        self.bias = np.zeros(buf.q.shape)
        self.P = np.zeros((6 * N, 6 * N))
        self.a_star = np.zeros(6)
        self.tau = np.zeros(buf.q.shape)
        self.internal = np.zeros((N, 6))
        self.eq_blocks = (
            Block("rigid_grasps", 0, 6 * N),
            Block("object_dynamics", 6 * N, n_eq),
        )
        blocks = [Block("torque_limits", 0, nJ)]
        if self.keep.size:
            blocks.append(
                Block("internal_wrench", nJ, nJ + self.keep.size, Priority.INTERNAL_WRENCH)
            )
        if self.horizon > 0:
            k = nJ + self.keep.size
            blocks.append(Block("joint_limits", k, k + nJ, Priority.JOINT_LIMITS))
        self.in_blocks = tuple(blocks)
        self.variables = layout.blocks
        # The problem over the arrays above, rewritten in place by every :meth:`problem`
        # (the solvers copy what they keep); :meth:`snapshot` is a copy to keep.
        self.live = QPProblem(
            H=self.H, g=self.g, A=self.A, b=self.b, C=self.C, l=self.l, u=self.u,
            lb=self.lb, ub=self.ub, eq_blocks=self.eq_blocks, in_blocks=self.in_blocks,
            variables=self.variables,
        )  # fmt: skip
        self._warm_up()

    def _warm_up(self) -> None:
        """Load (or compile) the kernels now, at assembly, not in the first control tick."""
        eye, zero3, zero6 = np.eye(3), np.zeros(3), np.zeros(6)
        a = self.arms
        for i, n in enumerate(a.dofs_list):
            a.M[i, :n, :n] = np.eye(n)
        build_qp(
            a.dofs, a.M, a.nle, a.g, a.J, a.Jdot, a.t, a.q, a.qd, a.posture, self.damping,
            self.taubar, self.vmax, self.qlo, self.qhi, a.twist[0], zero3, eye, zero3,
            self.point, self.mass,
            self.gravity, G0, self.com, self.inertia, eye, zero3, zero6, zero6, zero3,
            self.Kp, self.Kd, self.P_body, self.keep, self.bound_scales, self.horizon,
            self.w[0], self.w[1], self.w[2], *self.posture_gains, self.H, self.g, self.A,
            self.b, self.C, self.l, self.u, self.bias, self.P, self.a_star,
        )  # fmt: skip
        self.decode(np.zeros(self.H.shape[0]))
        kkt_residuals(self.live, np.zeros(self.g.size), np.zeros(self.b.size),
                      np.zeros(self.l.size), np.zeros(self.g.size))  # fmt: skip

    def problem(
        self, t: float, state: TeamState, q_posture: Sequence[np.ndarray]
    ) -> Reference | None:
        """Fill the QP arrays (:attr:`live`) for time ``t`` [s] and ``state``; returns the
        reference used, or None for a state of the wrong shape or not finite (the reference
        code then runs, and raises its clear error)."""
        hands = self.arms.load(state.q, state.qd, q_posture)
        if hands is None:
            return None
        pose = hands[0] * self.grasp_inv0
        ref = self.trajectory(t)
        R = pose.rotation
        rot_error = pin.log3(ref.pose.rotation @ R.T)
        w_track, w_effort, w_posture = self.w
        kp, kd, eps = self.posture_gains
        a = self.arms
        ok = build_qp(
            a.dofs, a.M, a.nle, a.g, a.J, a.Jdot, a.t, a.q, a.qd, a.posture, self.damping,
            self.taubar, self.vmax, self.qlo, self.qhi, a.twist[0], a.t[0], R,
            pose.translation, self.point,
            self.mass, self.gravity, G0, self.com, self.inertia, ref.pose.rotation,
            ref.pose.translation, ref.twist, ref.acceleration, rot_error, self.Kp, self.Kd,
            self.P_body, self.keep, self.bound_scales, self.horizon, w_track, w_effort,
            w_posture, kp, kd, eps, self.H, self.g, self.A, self.b, self.C, self.l, self.u,
            self.bias, self.P, self.a_star,
        )  # fmt: skip
        return ref if ok else None

    def snapshot(self) -> QPProblem:
        """The last :meth:`problem` as a :class:`QPProblem` that owns its arrays (copies: for
        a recorder, which keeps it; :attr:`live` is rewritten every tick)."""
        return QPProblem(
            H=self.H.copy(),
            g=self.g.copy(),
            A=self.A.copy(),
            b=self.b.copy(),
            C=self.C.copy(),
            l=self.l.copy(),
            u=self.u.copy(),
            lb=self.lb,
            ub=self.ub,
            eq_blocks=self.eq_blocks,
            in_blocks=self.in_blocks,
            variables=self.variables,
        )

    def decode(self, x: np.ndarray) -> tuple[tuple[np.ndarray, ...], np.ndarray, float]:
        """Clipped torques per arm [N m], the internal wrench (N, 6) [N; N m] and the peak
        ``|tau|/taubar`` of a solution ``x``."""
        a = self.arms
        peak = decode_torques(
            a.dofs, a.M, a.J, self.bias, self.taubar, self.P, x, self.tau, self.internal
        )
        torques = tuple(self.tau[i, :n].copy() for i, n in enumerate(a.dofs_list))
        return torques, self.internal.copy(), float(peak)

    def fallback_base(self) -> tuple[np.ndarray, ...]:
        """Gravity plus compensation torques of the last state [N m] (nothing solved yet)."""
        a = self.arms
        return tuple(
            a.g[i, :n] + self.damping[i, :n] * a.qd[i, :n] for i, n in enumerate(a.dofs_list)
        )
