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

from coop_qp.kernels import JIT
from coop_qp.kernels.qp_build import build_qp, decode_torques
from coop_qp.models.rigid_object import GRAVITY
from coop_qp.models.team import Team, TeamState
from coop_qp.models.trajectory import Reference, Trajectory
from coop_qp.qp.cooperative.constraints import G0, internal_scales
from coop_qp.qp.cooperative.formulation import FormulationSettings, Variant
from coop_qp.qp.cooperative.layout import Layout
from coop_qp.qp.problem import INF, Block, Priority, QPProblem, kkt_residuals

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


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
        m = max(team.dofs)
        self.dofs = np.array(team.dofs, dtype=np.int64)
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

        def pad(values: Sequence[np.ndarray]) -> np.ndarray:
            out = np.zeros((N, m))
            for i, v in enumerate(values):
                out[i, : v.size] = v
            return out

        arms = team.arms
        self.damping = pad([a.damping for a in arms])
        self.taubar = pad([a.limits.torque for a in arms])
        self.taubar[self.taubar == 0.0] = 1.0  # padding only: never read for a real joint
        self.vmax = pad([a.limits.velocity for a in arms])
        self.qlo = pad([a.limits.position_lower for a in arms])
        self.qhi = pad([a.limits.position_upper for a in arms])
        self.M = np.zeros((N, m, m))
        self.nle = np.zeros((N, m))
        self.g_arm = np.zeros((N, m))
        self.J = np.zeros((N, 6, m))
        self.Jdot = np.zeros((N, 6))
        self.hand_t = np.zeros((N, 3))
        self.q = np.zeros((N, m))
        self.qd = np.zeros((N, m))
        self.posture = np.zeros((N, m))
        self.hand0_twist = np.zeros(6)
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
        self.bias = np.zeros((N, m))
        self.P = np.zeros((6 * N, 6 * N))
        self.a_star = np.zeros(6)
        self.tau = np.zeros((N, m))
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
        # Per arm: its Pinocchio model and data, and views of its rows in the stacked arrays.
        self._arm_views = [
            (a.model, a.data, a.ee_frame, a._fill_lower, self.M[i, : a.nv, : a.nv],
             self.nle[i, : a.nv], self.g_arm[i, : a.nv], self.J[i, :, : a.nv], self.Jdot[i],
             self.hand_t[i], self.q[i, : a.nv], self.qd[i, : a.nv])
            for i, a in enumerate(arms)
        ]  # fmt: skip
        self._posture_views = [self.posture[i, : a.nv] for i, a in enumerate(arms)]
        self._warm_up()

    def _warm_up(self) -> None:
        """Load (or compile) the kernels now, at assembly, not in the first control tick."""
        eye, zero3, zero6 = np.eye(3), np.zeros(3), np.zeros(6)
        for i, n in enumerate(self.team.dofs):
            self.M[i, :n, :n] = np.eye(n)
        build_qp(
            self.dofs, self.M, self.nle, self.g_arm, self.J, self.Jdot, self.hand_t,
            self.q, self.qd, self.posture, self.damping, self.taubar, self.vmax, self.qlo,
            self.qhi, self.hand0_twist, zero3, eye, zero3, self.point, self.mass,
            self.gravity, G0, self.com, self.inertia, eye, zero3, zero6, zero6, zero3,
            self.Kp, self.Kd, self.P_body, self.keep, self.bound_scales, self.horizon,
            self.w[0], self.w[1], self.w[2], *self.posture_gains, self.H, self.g, self.A,
            self.b, self.C, self.l, self.u, self.bias, self.P, self.a_star,
        )  # fmt: skip
        self.decode(np.zeros(self.H.shape[0]))
        kkt_residuals(self.live, np.zeros(self.g.size), np.zeros(self.b.size),
                      np.zeros(self.l.size), np.zeros(self.g.size))  # fmt: skip

    def problem(self, t: float, state: TeamState, q_posture: Sequence[np.ndarray]) -> Reference:
        """Fill the QP arrays (:attr:`live`) for time ``t`` [s] and ``state``; returns the
        reference used."""
        for i, (model, data, frame, fill_lower, M, nle, g_arm, J, Jdot, hand_t, q_i, qd_i) in (
            enumerate(self._arm_views)
        ):  # fmt: skip
            q = np.asarray(state.q[i], dtype=float)
            qd = np.asarray(state.qd[i], dtype=float)
            pin.computeAllTerms(model, data, q, qd)
            pin.updateFramePlacement(model, data, frame)
            M[...] = np.triu(data.M) + np.triu(data.M, 1).T if fill_lower else data.M
            nle[...] = data.nle
            g_arm[...] = data.g
            J[...] = pin.getFrameJacobian(model, data, frame, _LWA)
            Jdot[...] = pin.getFrameClassicalAcceleration(model, data, frame, _LWA).vector
            hand_t[...] = data.oMf[frame].translation
            q_i[...] = q
            qd_i[...] = qd
            if i == 0:
                self.hand0_twist[:] = pin.getFrameVelocity(model, data, frame, _LWA).vector
                pose = data.oMf[frame] * self.grasp_inv0
        for posture, target in zip(self._posture_views, q_posture, strict=True):
            posture[...] = target
        ref = self.trajectory(t)
        R = pose.rotation
        rot_error = pin.log3(ref.pose.rotation @ R.T)
        w_track, w_effort, w_posture = self.w
        kp, kd, eps = self.posture_gains
        build_qp(
            self.dofs, self.M, self.nle, self.g_arm, self.J, self.Jdot, self.hand_t,
            self.q, self.qd, self.posture, self.damping, self.taubar, self.vmax, self.qlo,
            self.qhi, self.hand0_twist, self.hand_t[0], R, pose.translation, self.point,
            self.mass, self.gravity, G0, self.com, self.inertia, ref.pose.rotation,
            ref.pose.translation, ref.twist, ref.acceleration, rot_error, self.Kp, self.Kd,
            self.P_body, self.keep, self.bound_scales, self.horizon, w_track, w_effort,
            w_posture, kp, kd, eps, self.H, self.g, self.A, self.b, self.C, self.l, self.u,
            self.bias, self.P, self.a_star,
        )  # fmt: skip
        return ref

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
        peak = decode_torques(
            self.dofs, self.M, self.J, self.bias, self.taubar, self.P, x, self.tau, self.internal
        )
        torques = tuple(self.tau[i, :n].copy() for i, n in enumerate(self.team.dofs))
        return torques, self.internal.copy(), float(peak)

    def fallback_base(self) -> tuple[np.ndarray, ...]:
        """Gravity plus compensation torques of the last state [N m] (nothing solved yet)."""
        return tuple(
            self.g_arm[i, :n] + self.damping[i, :n] * self.qd[i, :n]
            for i, n in enumerate(self.team.dofs)
        )
