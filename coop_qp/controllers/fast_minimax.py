"""The ``qp_minimax`` controller's fast path: its QP derived from the ``qp`` controller's
compiled build (:class:`~coop_qp.controllers.fast_qp.FastQP`), not written again.

The minimax QP (``docs/qp.md``) shares every row and cost term of the weighted one but
three, so it is the weighted QP built with a zero tracking weight, then:

* one more variable, the peak ratio ``t`` (last), boxed ``0 <= t <= 1``, with the cost
  ``w_t t + eps t^2``;
* the tracking as an equality ``a = F*`` (6 rows after the physics, priority ``TRACKING``),
  ``F*`` the desired acceleration the compiled build computed;
* the torque rows ``l <= T x <= u`` replaced by the peak rows ``T x - t <= -t0`` and
  ``T x + t >= -t0`` (``t0 = bias / taubar``), the internal-wrench and joint-limit rows kept.

Everything else (arm and object terms, grasps, effort, posture, regularization, internal
projector, decoding) is the weighted path's, so a change there reaches this path too. The
tests compare the matrices with the reference builder (:func:`build_problem` with the
minimax variant) and the torques with the reference path.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from coop_qp.controllers.fast_qp import FastQP, fast_qp_path_refusal
from coop_qp.models.team import Team, TeamState
from coop_qp.models.trajectory import Reference, Trajectory
from coop_qp.qp.cooperative.formulation import FormulationSettings, Variant, make_layout
from coop_qp.qp.problem import INF, Block, Priority, QPProblem

FAST_MINIMAX_PATH = "compiled minimax QP (weighted build + peak rows)"


def weighted_twin(settings: FormulationSettings) -> FormulationSettings:
    """The weighted formulation whose build the minimax QP derives from: same rows and
    weights, no tracking cost (the minimax variant has the tracking as an equality)."""
    return replace(
        settings,
        variant=Variant.WEIGHTED,
        weights=replace(settings.weights, tracking=np.zeros(6)),
    )


def fast_minimax_refusal(team: Team, settings: FormulationSettings) -> str | None:
    """Why the minimax fast path does not cover this configuration, or None if it does
    (what the weighted build covers: :func:`fast_qp_path_refusal`)."""
    twin = weighted_twin(settings)
    return fast_qp_path_refusal(team, twin, make_layout(team.dofs, twin))


class FastMinimax:
    """Builds one tick's minimax :class:`QPProblem` from the weighted compiled build.

    Same interface as :class:`FastQP` (:meth:`problem`, :attr:`live`, :meth:`snapshot`,
    :meth:`decode`, :meth:`fallback_base`), so the QP controller runs either.
    :attr:`ticks` counts the problems it built.

    Args:
        team, trajectory, point, Kp, Kd, internal_body, internal_rows: as :class:`FastQP`.
        settings: the minimax formulation (covered: :func:`fast_minimax_refusal`).
        friction_compensation: compensate the arms' dry friction (as :class:`FastQP`).
    """

    def __init__(
        self,
        team: Team,
        trajectory: Trajectory,
        settings: FormulationSettings,
        point: np.ndarray,
        Kp: np.ndarray,
        Kd: np.ndarray,
        internal_body: np.ndarray,
        internal_rows: np.ndarray,
        friction_compensation: bool = True,
    ) -> None:
        twin = weighted_twin(settings)
        layout = make_layout(team.dofs, twin)
        self.weighted = w = FastQP(
            team, trajectory, twin, layout, (point, Kp, Kd), (internal_body, internal_rows),
            friction_compensation,
        )  # fmt: skip
        n0, nJ = w.qp.H.shape[0], layout.n_joints
        e0, i0 = w.qp.A.shape[0], w.qp.C.shape[0]
        n, self.n0, self.nJ, self.e0 = n0 + 1, n0, nJ, e0
        a = layout.a
        self.H = np.zeros((n, n))
        self.g = np.zeros(n)
        self.A = np.zeros((e0 + 6, n))
        self.b = np.zeros(e0 + 6)
        self.C = np.zeros((i0 + nJ, n))
        self.l = np.zeros(i0 + nJ)
        self.u = np.zeros(i0 + nJ)
        # The rows and costs of t and of the tracking equality never change.
        self.H[n0, n0] = 2.0 * settings.weights.regularization
        self.g[n0] = settings.weights.peak
        self.A[e0 + np.arange(6), a.start + np.arange(6)] = 1.0
        self.C[:nJ, n0] = -1.0
        self.C[nJ : 2 * nJ, n0] = 1.0
        self.l[:nJ] = -INF
        self.u[nJ : 2 * nJ] = INF
        self.lb = np.full(n, -INF)
        self.ub = np.full(n, INF)
        self.lb[n0], self.ub[n0] = 0.0, 1.0
        self.lb.flags.writeable = False
        self.ub.flags.writeable = False
        # -t0 = -bias / taubar of every real joint, read from the weighted build's arrays.
        dofs = w.buffers.dofs_list
        self._joints = (
            np.repeat(np.arange(len(dofs)), dofs),
            np.concatenate([np.arange(k) for k in dofs]),
        )
        self._inv_limit = 1.0 / w.arms.taubar[self._joints]
        self.eq_blocks = (*w.eq_blocks, Block("tracking", e0, e0 + 6, Priority.TRACKING))
        rest = tuple(Block(b.name, b.start + nJ, b.stop + nJ, b.priority) for b in w.in_blocks[1:])
        self.in_blocks = (Block("peak_upper", 0, nJ), Block("peak_lower", nJ, 2 * nJ), *rest)
        self.variables = (*layout.blocks, Block("t", n0, n))
        self.ticks = 0  # problems built (the tests assert that this path ran)
        self.live = QPProblem(
            H=self.H, g=self.g, A=self.A, b=self.b, C=self.C, l=self.l, u=self.u,
            lb=self.lb, ub=self.ub, eq_blocks=self.eq_blocks, in_blocks=self.in_blocks,
            variables=self.variables,
        )  # fmt: skip

    def problem(
        self,
        t: float,
        state: TeamState,
        q_posture: Sequence[np.ndarray],
        offset: np.ndarray | None = None,
    ) -> Reference | None:
        """Fill :attr:`live` for time ``t`` [s] and ``state`` (None: the weighted build
        declined the state; the reference code then runs)."""
        w = self.weighted
        ref = w.problem(t, state, q_posture, offset)
        if ref is None:
            return None
        n0, nJ, e0 = self.n0, self.nJ, self.e0
        self.H[:n0, :n0] = w.qp.H
        self.g[:n0] = w.qp.g
        self.A[:e0, :n0] = w.qp.A
        self.b[:e0] = w.qp.b
        self.b[e0:] = w.qp.a_star
        torque = w.qp.C[:nJ]
        self.C[:nJ, :n0] = torque
        self.C[nJ : 2 * nJ, :n0] = torque
        self.C[2 * nJ :, :n0] = w.qp.C[nJ:]
        r0 = -(self._inv_limit * w.qp.bias[self._joints])
        self.u[:nJ] = r0
        self.l[nJ : 2 * nJ] = r0
        self.l[2 * nJ :] = w.qp.l[nJ:]
        self.u[2 * nJ :] = w.qp.u[nJ:]
        self.ticks += 1
        return ref

    def snapshot(self) -> QPProblem:
        """The last :meth:`problem` as a :class:`QPProblem` that owns its arrays."""
        return replace(
            self.live,
            H=self.H.copy(),
            g=self.g.copy(),
            A=self.A.copy(),
            b=self.b.copy(),
            C=self.C.copy(),
            l=self.l.copy(),
            u=self.u.copy(),
        )

    def decode(self, x: np.ndarray) -> tuple[tuple[np.ndarray, ...], np.ndarray, float]:
        """As :meth:`FastQP.decode` (``t`` is not needed: the torques are recomputed)."""
        return self.weighted.decode(x[: self.n0])

    def fallback_base(self) -> tuple[np.ndarray, ...]:
        """Gravity plus compensation torques of the last state [N m]."""
        return self.weighted.fallback_base()
