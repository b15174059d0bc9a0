"""The whole-body cooperative QP of one tick, from a
:class:`~coop_qp.qp.cooperative.model.TickModel`.

Two variants share the constraints (``docs/qp.md`` has the math with units):

* ``WEIGHTED``: tracking, effort, posture and regularization in the cost;
* ``MINIMAX``: minimize the largest ``|tau_ij| / taubar_ij`` with the object's desired
  acceleration as a (relaxable) equality; effort and posture as small secondary costs.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from coop_qp.models.contact import ContactPad
from coop_qp.qp.builder import ProblemBuilder
from coop_qp.qp.cooperative import constraints as con
from coop_qp.qp.cooperative import costs
from coop_qp.qp.cooperative.contact_constraints import (
    ConeSettings,
    add_friction_cones,
    add_pad_centring,
)
from coop_qp.qp.cooperative.layout import Layout, TorqueFormulation
from coop_qp.qp.cooperative.model import TickModel
from coop_qp.qp.problem import QPProblem


class Variant(Enum):
    """Which QP: the weighted one or the minimax-effort one."""

    WEIGHTED = "qp"
    MINIMAX = "qp_minimax"


@dataclass(frozen=True)
class FormulationSettings:
    """Everything that shapes the QP besides the tick's state.

    Attributes:
        variant: weighted or minimax.
        torques: torques explicit or eliminated.
        weights: cost weights.
        internal_force: bound on each internal force component [N] (None: no bound).
        internal_moment: bound on each internal moment component [N m].
        squeeze: desired squeeze [N] towards the grasp centroid (None: no equality).
        joint_limit_horizon: horizon of the joint-limit acceleration bounds [s] (None: off).
        pads: per arm, the friction pad of a contact grasp or None (a weld); empty: all welds.
        cones: how the pads' wrenches are kept in their cones (used when a pad is given).
        pad_centring: weight of the pads' moments in the cost [-]
            (:func:`~coop_qp.qp.cooperative.contact_constraints.add_pad_centring`).
    """

    variant: Variant
    torques: TorqueFormulation
    weights: costs.CostWeights
    internal_force: float | None = 20.0
    internal_moment: float | None = 5.0
    squeeze: float | None = None
    joint_limit_horizon: float | None = 0.1
    pads: tuple[ContactPad | None, ...] = ()
    cones: ConeSettings = ConeSettings()
    pad_centring: float = 1.0

    @property
    def has_contacts(self) -> bool:
        return any(p is not None for p in self.pads)


def make_layout(dofs: list[int], settings: FormulationSettings) -> Layout:
    return Layout(dofs, settings.torques, minimax=settings.variant is Variant.MINIMAX)


def build_problem(
    layout: Layout,
    tick: TickModel,
    settings: FormulationSettings,
    wrench_offset: np.ndarray | None = None,
) -> QPProblem:
    """The QP of one tick (module docstring).

    ``wrench_offset`` (6N,) [N; N m]: the measured grasp wrenches minus the planned ones
    (an estimate of what the model misses); the internal-wrench bounds and the friction
    cones then bound ``F + offset``, what will be measured. None: 0."""
    s = settings
    w = s.weights
    b = ProblemBuilder(layout.n, layout.blocks)
    minimax = s.variant is Variant.MINIMAX
    # Equalities: physics first (hard), then the relaxable ones.
    con.add_rigid_grasps(b, layout, tick)
    con.add_object_dynamics(b, layout, tick)
    con.add_arm_dynamics(b, layout, tick)
    if minimax:
        con.add_tracking_equality(b, layout, tick)
    force = s.internal_force if s.internal_force is not None else 1.0
    moment = s.internal_moment if s.internal_moment is not None else 1.0
    if s.squeeze is not None:
        con.add_squeeze(b, layout, tick, s.squeeze, force, moment)
    # Inequalities.
    torques = con.torque_map(layout, tick)
    if minimax:
        con.add_peak_ratio(b, layout, torques)
    else:
        con.add_torque_limits(b, layout, torques)
    if s.internal_force is not None and s.internal_moment is not None:
        con.add_internal_wrench_bounds(
            b, layout, tick, s.internal_force, s.internal_moment, wrench_offset
        )
    if s.joint_limit_horizon is not None:
        con.add_joint_limits(b, layout, tick, s.joint_limit_horizon)
    if s.has_contacts:
        select = np.zeros((6 * tick.n_arms, layout.n))
        select[:, layout.wrenches] = np.eye(6 * tick.n_arms)
        zero = np.zeros(6 * tick.n_arms)
        offset = zero if wrench_offset is None else wrench_offset
        axes = [a.terms.pose.rotation for a in tick.arms]
        weight = tick.object.mass * con.G0
        add_friction_cones(b, select, offset, s.pads, axes, s.cones, weight)
        add_pad_centring(b, select, zero, s.pads, axes, s.pad_centring, weight)
    # Cost.
    if minimax:
        costs.add_peak(b, layout, w.peak)
    else:
        costs.add_tracking(b, layout, tick, w.tracking)
    costs.add_effort(b, torques, w.effort)
    costs.add_posture(b, layout, tick, w.posture, w.posture_kp, w.posture_kd)
    costs.add_regularization(b, layout, tick, w.regularization)
    return b.build()


@dataclass(frozen=True)
class Decoded:
    """The physical quantities of a QP solution."""

    torques: tuple[np.ndarray, ...]  # per arm commanded torques [N m]
    accelerations: tuple[np.ndarray, ...]  # per arm qdd [rad/s^2]
    wrenches: np.ndarray  # (N, 6) grasp wrenches on the object [N; N m]
    acceleration: np.ndarray  # (6,) of O [m/s^2; rad/s^2]


def decode(layout: Layout, tick: TickModel, x: np.ndarray) -> Decoded:
    """Torques, accelerations and wrenches from a solution vector."""
    T, t0, _ = con.torque_map(layout, tick)
    tau = T @ x + t0
    out, k = [], 0
    for n in layout.dofs:
        out.append(tau[k : k + n].copy())
        k += n
    return Decoded(
        torques=tuple(out),
        accelerations=tuple(x[sl].copy() for sl in layout.qdd),
        wrenches=np.array([x[sl] for sl in layout.F]),
        acceleration=x[layout.a].copy(),
    )
