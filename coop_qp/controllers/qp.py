"""The whole-body cooperative QP controllers ``qp`` and ``qp_minimax``.

Every tick: the team's state -> :func:`~coop_qp.qp.cooperative.model.tick_model` -> one QP over
accelerations, grasp wrenches and (eliminated or explicit) torques
(:func:`~coop_qp.qp.cooperative.formulation.build_problem`) -> a persistent solver with relaxation
(:class:`~coop_qp.qp.relaxation.RelaxingSolver`) -> the commanded torques. If no
relaxation level solves, the last accepted torques (clipped to the limits) are commanded
again and the tick counts as failed. See ``docs/qp.md``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from coop_qp.controllers.controller import Controller, ControlOutput
from coop_qp.controllers.fast_minimax import (
    FAST_MINIMAX_PATH,
    FastMinimax,
    fast_minimax_refusal,
)
from coop_qp.controllers.fast_qp import PATH_NAME, FastQP, fast_qp_path_refusal
from coop_qp.controllers.gains import ObjectTracking
from coop_qp.models.contact import ContactPad
from coop_qp.models.grasp import (
    INTERNAL_MARGIN,
    INTERNAL_MARGIN_DRY_FRICTION,
    non_squeezing_projector,
)
from coop_qp.models.team import Team, TeamState
from coop_qp.models.trajectory import Reference, Trajectory
from coop_qp.params import param
from coop_qp.qp.cooperative.contact_constraints import ConeSettings
from coop_qp.qp.cooperative.costs import CostWeights
from coop_qp.qp.cooperative.formulation import (
    FormulationSettings,
    Variant,
    build_problem,
    decode,
    make_layout,
)
from coop_qp.qp.cooperative.layout import TorqueFormulation
from coop_qp.qp.cooperative.model import TickModel, independent_rows, tick_model
from coop_qp.qp.daqp_solver import make_direct_solver, stage_backends
from coop_qp.qp.problem import QPProblem
from coop_qp.qp.relaxation import RELAXATION_ORDER, RelaxedSolution, RelaxingSolver
from coop_qp.qp.solver import Backend, FallbackSolver, QPSolver, Tolerances

DEFAULT_WRENCH_FEEDBACK = 20.0  # [1/s] with friction grasps (README, "Friction grasps")
_NOT_RELAXED = np.zeros(len(RELAXATION_ORDER))  # qp_relaxed_priorities of most ticks
_NOT_RELAXED.flags.writeable = False


@dataclass(frozen=True)
class QPParams(ObjectTracking):
    """Parameters of the ``qp`` and ``qp_minimax`` controllers (``[controller]`` table)."""

    tracking_weight: float = param(
        1e3, unit="s^4/m^2", positive=True, help="weight of the object's linear acceleration error"
    )
    tracking_weight_rot: float = param(
        1e3, unit="s^4/rad^2", positive=True, help="weight of the angular acceleration error"
    )
    effort_weight: float = param(
        1.0, unit="-", nonnegative=True, help="weight of sum (tau/tau_limit)^2"
    )
    posture_weight: float = param(
        1.0, unit="s^4/rad^2", nonnegative=True, help="weight of the null-space posture cost"
    )
    posture_kp: float = param(25.0, unit="1/s^2", nonnegative=True, help="posture stiffness")
    posture_kd: float = param(10.0, unit="1/s", nonnegative=True, help="posture damping")
    regularization: float = param(
        1e-6, unit="s^4/rad^2", nonnegative=True, help="weight of |x|^2 (scaled variables)"
    )
    peak_weight: float = param(
        100.0,
        unit="-",
        positive=True,
        help="qp_minimax: weight of the peak torque ratio t (>> effort_weight: the effort "
        "only breaks ties)",
    )
    internal_wrench_bounds: bool = param(True, help="bound the internal wrench")
    internal_force_max: float = param(
        20.0, unit="N", positive=True, help="bound on each internal force component, per grasp"
    )
    internal_moment_max: float = param(
        5.0, unit="N m", positive=True, help="bound on each internal moment component, per grasp"
    )
    internal_margin: float | None = param(
        None,
        unit="-",
        nonnegative=True,
        help="the QP keeps the internal wrench within (1 - margin) of its bounds, so that the "
        "wrench measured at the (soft, stabilized) MuJoCo welds stays within them; unset: "
        "0.01, or 0.12 where an arm has dry friction (its unmodelled torque at rest)",
    )
    squeeze: float | None = param(
        None, unit="N", help="desired squeeze towards the grasp centroid (equality); off if unset"
    )
    wrench_feedback: float | None = param(
        None,
        unit="1/s",
        nonnegative=True,
        help="bandwidth of the outer loop on the measured grasp wrenches: the internal bounds "
        "and the friction cones are shifted by the low-passed (measured - planned) wrench, so "
        "that they hold as measured; 0: off; unset: 20 with friction grasps, off with welds",
    )
    contact_min_force: float = param(
        5.0, unit="N", positive=True, help="friction grasps: smallest normal force of each pad"
    )
    contact_max_force: float = param(
        200.0, unit="N", positive=True, help="friction grasps: largest normal force (crushing)"
    )
    contact_margin: float = param(
        0.2,
        unit="-",
        nonnegative=True,
        help="friction grasps: fraction of each pad's cone kept free (0: up to the boundary)",
    )
    contact_centring_weight: float = param(
        1.0,
        unit="-",
        nonnegative=True,
        help="friction grasps: weight of the pads' moments (centre of pressure off centre)",
    )
    joint_limits: bool = param(True, help="joint position/velocity limits as acceleration bounds")
    joint_limit_horizon: float = param(
        0.1, unit="s", positive=True, help="horizon of the joint-limit acceleration bounds"
    )
    torques: TorqueFormulation = param(
        TorqueFormulation.ELIMINATED, help="joint torques 'eliminated' or 'explicit' variables"
    )
    solver: Backend = param(
        Backend.AUTO,
        help="auto: daqp for the qp controller's QP and proxqp for its relaxation stages, "
        "daqp for every stage of qp_minimax (each where it wins: docs/performance.md); or "
        "one backend for every stage: proxqp (persistent, warm started), daqp, quadprog, ...",
    )
    eps_abs: float = param(1e-9, unit="-", positive=True, help="ProxQP absolute tolerance")
    max_iter: int = param(300, positive=True, help="ProxQP iteration cap per solve")
    time_budget: float = param(
        1e-3,
        unit="s",
        positive=True,
        help="what the QP and its relaxation may spend per tick: they stop there and return "
        "the best answer accepted so far, else the fallback (budget_exceeded_ticks); qp: "
        "wall time; qp_minimax: solver iterations at their nominal cost (machine-independent)",
    )

    def __post_init__(self) -> None:
        if self.internal_margin is not None and not 0.0 <= self.internal_margin < 1.0:
            raise ValueError(
                f"internal_margin must be in [0, 1), got {self.internal_margin!r}; it is the "
                f"fraction of the internal-wrench bounds kept free (0.01 = 1 %)."
            )
        if not 0.0 <= self.contact_margin < 1.0:
            raise ValueError(
                f"contact_margin must be in [0, 1), got {self.contact_margin!r}; it is the "
                f"fraction of each pad's friction cone kept free (0.2 = 20 %)."
            )
        if self.squeeze is not None and not np.isfinite(self.squeeze):
            raise ValueError(f"squeeze must be a finite force [N], got {self.squeeze!r}.")


@dataclass(frozen=True)
class MinimaxQPParams(QPParams):
    """Parameters of ``qp_minimax``: those of ``qp``. Its ``time_budget`` (1 ms) counts
    solver iterations, not wall time (:class:`MinimaxQPController`), so a run's result does
    not depend on the machine's speed or load."""


def settings_from_params(
    params: QPParams,
    variant: Variant,
    pads: tuple[ContactPad | None, ...] = (),
    dry_friction: bool = False,
) -> FormulationSettings:
    """The formulation a parameter table describes; ``pads`` per arm (None: a weld).

    With friction grasps the per-axis internal-wrench bounds are replaced by the pads'
    cones (with the minimum and maximum normal force): a squeeze the cones need would
    otherwise be clipped by bounds picked for welds."""
    p = params
    weights = CostWeights(
        tracking=np.array([p.tracking_weight] * 3 + [p.tracking_weight_rot] * 3),
        effort=p.effort_weight,
        posture=p.posture_weight,
        posture_kp=p.posture_kp,
        posture_kd=p.posture_kd,
        regularization=p.regularization,
        peak=p.peak_weight,
    )
    contacts = any(pad is not None for pad in pads)
    bounds = p.internal_wrench_bounds and not contacts
    margin = p.internal_margin
    if margin is None:
        margin = INTERNAL_MARGIN_DRY_FRICTION if dry_friction else INTERNAL_MARGIN
    keep = 1.0 - margin
    return FormulationSettings(
        variant=variant,
        torques=p.torques,
        weights=weights,
        internal_force=keep * p.internal_force_max if bounds else None,
        internal_moment=keep * p.internal_moment_max if bounds else None,
        squeeze=p.squeeze,
        joint_limit_horizon=p.joint_limit_horizon if p.joint_limits else None,
        pads=tuple(pads) if contacts else (),
        cones=ConeSettings(p.contact_min_force, p.contact_max_force, p.contact_margin),
        pad_centring=p.contact_centring_weight,
    )


class QPController(Controller):
    """The weighted whole-body QP (``qp``); :class:`MinimaxQPController` is the minimax one.

    Args:
        team: arms, grasps and the believed object.
        trajectory: desired object motion.
        params: weights, bounds, solver.

    Attributes:
        backends: ``(hard stage, relaxation stages)``, what ``params.solver`` resolved to.
        recorder: set to a list to append every tick's :class:`QPProblem` (tests, benchmarks).
        relaxations: ``(t, level, relaxed block names)`` of every relaxed or failed tick.
    """

    name = "qp"
    variant = Variant.WEIGHTED
    params_type: type[QPParams] = QPParams

    def __init__(self, team: Team, trajectory: Trajectory, params: QPParams | None = None) -> None:
        self.team = team
        self.trajectory = trajectory
        self.params = params or self.params_type()
        p = self.params
        self.point = (
            team.object.com.copy() if p.operational_point is None else np.array(p.operational_point)
        )
        self.Kp = np.array([p.kp] * 3 + [p.kp_rot] * 3)
        self.Kd = np.array([p.kd] * 3 + [p.kd_rot] * 3)
        dry = any(bool(np.any(a.friction > 0)) for a in team.arms)
        self.settings = settings_from_params(p, self.variant, team.pads, dry)
        self.layout = make_layout(team.dofs, self.settings)
        tolerances = Tolerances(eps_abs=p.eps_abs, max_iter=p.max_iter)
        hard, stages = stage_backends(p.solver, minimax=self.variant is Variant.MINIMAX)
        self.backends = (hard, stages)
        self.solver = RelaxingSolver(
            lambda: make_direct_solver(stages, tolerances),
            lambda: make_direct_solver(hard, tolerances),
        )
        # The full sequence of stages (qp/relaxation.py): the weighted QP's ProxQP stages on
        # pads near their cones do not always solve the lowest stage alone where the full
        # sequence does; qp_minimax (DAQP stages) tries the lowest first.
        self.solver.lowest_first = False
        self.q_posture = [a.home for a in team.arms]
        # Grasp points in the object frame -> the internal-wrench projector, rotated each tick.
        self.internal_body = non_squeezing_projector(np.array([g.translation for g in team.grasps]))
        self.internal_rows = independent_rows(self.internal_body)
        # The compiled path where it covers the configuration (fast_qp.py), else None.
        self.fast_path_refusal = fast_qp_path_refusal(team, self.settings, self.layout)
        self.fast: FastQP | FastMinimax | None = None
        if self.fast_path_refusal is None:
            self.fast = FastQP(
                team, trajectory, self.settings, self.layout, (self.point, self.Kp, self.Kd),
                (self.internal_body, self.internal_rows), p.friction_compensation,
            )  # fmt: skip
        self.fast_path: str | None = PATH_NAME if self.fast is not None else None
        self.reference_ticks = 0
        self.recorder: list[QPProblem] | None = None
        self.relaxations: list[tuple[float, int, tuple[str, ...]]] = []
        self.last: RelaxedSolution | None = None
        self._last_torques: tuple[np.ndarray, ...] | None = None
        self._planned: np.ndarray | None = None  # (6N,) last tick's planned grasp wrenches
        self.wrench_offset = np.zeros(6 * team.n_arms)  # [N; N m] measured - planned
        self._t_prev: float | None = None

    def reset(self, state: TeamState) -> None:
        self.q_posture = [np.array(q, dtype=float) for q in state.q]
        self._last_torques = None
        self.relaxations = []
        self._planned = None
        self.wrench_offset = np.zeros(6 * self.team.n_arms)
        self._t_prev = None
        self.reference_ticks = 0

    def _update_offset(self, t: float, state: TeamState) -> np.ndarray | None:
        """Low-pass ``(measured - planned)`` grasp wrenches (the wrist sensors of this tick
        read the wrenches of the last tick's plan); None while the loop is off."""
        gain = self.params.wrench_feedback
        if gain is None:
            gain = DEFAULT_WRENCH_FEEDBACK if self.team.has_contacts else 0.0
        if gain <= 0:
            return None
        dt = 0.0 if self._t_prev is None else max(t - self._t_prev, 0.0)
        self._t_prev = t
        if self._planned is not None and state.grasp_wrenches is not None and dt > 0:
            error = np.asarray(state.grasp_wrenches, dtype=float).reshape(-1) - self._planned
            self.wrench_offset += min(gain * dt, 1.0) * (error - self.wrench_offset)
        return self.wrench_offset

    def tick(self, t: float, state: TeamState) -> TickModel:
        """The QP's view of the team at ``t``."""
        return tick_model(
            self.team,
            state,
            self.trajectory(t),
            self.point,
            self.Kp,
            self.Kd,
            self.q_posture,
            self.params.friction_compensation,
            self.internal_body,
            self.internal_rows,
        )

    def _fallback(self, tick: TickModel) -> tuple[np.ndarray, ...]:
        """Torques when nothing solved: the last accepted ones, else gravity, clipped."""
        if self._last_torques is not None:
            base = self._last_torques
        else:
            base = tuple(a.terms.g + a.compensation for a in tick.arms)
        return tuple(
            np.clip(tau, -a.torque_limit, a.torque_limit)
            for tau, a in zip(base, tick.arms, strict=True)
        )

    def compute(self, t: float, state: TeamState) -> ControlOutput:
        offset = self._update_offset(t, state)
        if self.fast is not None:
            out = self._compute_fast(t, state, offset)
            if out is not None:
                return out
        self.reference_ticks += 1
        tick = self.tick(t, state)
        problem = build_problem(self.layout, tick, self.settings, offset)
        if self.recorder is not None:
            self.recorder.append(problem)
        result = self.solver.solve(problem, time.perf_counter() + self.params.time_budget)
        self.last = result
        internal = np.full((tick.n_arms, 6), np.nan)
        planned = np.full((tick.n_arms, 6), np.nan)
        if result.found:
            decoded = decode(self.layout, tick, result.solution.x)
            internal = (tick.object.internal @ decoded.wrenches.reshape(-1)).reshape(-1, 6)
            planned = decoded.wrenches
            self._planned = decoded.wrenches.reshape(-1).copy()
            # The solver meets the limits to its tolerance (1e-9 of the limit); clip that away.
            torques = tuple(
                np.clip(tau, -a.torque_limit, a.torque_limit)
                for tau, a in zip(decoded.torques, tick.arms, strict=True)
            )
            self._last_torques = torques
        else:
            torques = self._fallback(tick)
        ratio = max(
            float(np.max(np.abs(tau) / a.torque_limit))
            for tau, a in zip(torques, tick.arms, strict=True)
        )
        return self._output(t, result, torques, internal, planned, ratio, tick.reference, offset)

    def _compute_fast(
        self, t: float, state: TeamState, offset: np.ndarray | None
    ) -> ControlOutput | None:
        """:meth:`compute` by the compiled path (same QP, same solver, same outputs), or
        None for a state it does not take (nothing else has changed: the readable builder
        runs)."""
        fast = self.fast
        assert fast is not None
        reference = fast.problem(t, state, self.q_posture, offset)
        if reference is None:
            return None
        problem = fast.live
        if self.recorder is not None:
            self.recorder.append(fast.snapshot())
        result = self.solver.solve(problem, time.perf_counter() + self.params.time_budget)
        self.last = result
        if result.found:
            torques, internal, ratio = fast.decode(result.solution.x)
            planned = result.solution.x[self.layout.wrenches].reshape(-1, 6).copy()
            self._planned = planned.reshape(-1).copy()
            self._last_torques = torques
        else:
            planned = np.full((self.team.n_arms, 6), np.nan)
            internal = np.full((self.team.n_arms, 6), np.nan)
            base = self._last_torques if self._last_torques is not None else fast.fallback_base()
            limits = [a.limits.torque for a in self.team.arms]
            torques = tuple(np.clip(tau, -lim, lim) for tau, lim in zip(base, limits, strict=True))
            ratio = max(
                float(np.max(np.abs(tau) / lim)) for tau, lim in zip(torques, limits, strict=True)
            )
        return self._output(t, result, torques, internal, planned, ratio, reference, offset)

    def _output(
        self,
        t: float,
        result: RelaxedSolution,
        torques: tuple[np.ndarray, ...],
        internal: np.ndarray,
        planned: np.ndarray,
        ratio: float,
        reference: Reference,
        offset: np.ndarray | None,
    ) -> ControlOutput:
        """The command and the tick's diagnostics (both paths): ``planned`` the grasp wrenches
        of the solution (N, 6), ``offset`` the outer loop's wrench offset (None: off)."""
        if result.level != 0:
            self.relaxations.append((t, result.level, result.relaxed))
        relaxed_mask = (
            np.array([float(p in result.priorities) for p in RELAXATION_ORDER])
            if result.priorities
            else _NOT_RELAXED
        )
        info: dict[str, float | np.ndarray] = {
            "qp_iterations": float(result.iterations),
            "qp_solve_time_us": result.solve_time_us,
            "qp_relaxed": float(result.level > 0),
            "qp_failed": float(not result.found),
            "qp_relaxed_priorities": relaxed_mask,
            "qp_peak_ratio": ratio,
            "qp_internal_wrench": internal,
            "qp_grasp_wrenches": planned,
            "qp_budget_exceeded": float(result.budget_exceeded),
        }
        if offset is not None:
            info["qp_wrench_offset"] = offset.reshape(-1, 6)
        return ControlOutput(torques=torques, reference=reference, info=info)


class MinimaxQPController(QPController):
    """``qp_minimax``: minimize the largest ``|tau_ij| / taubar_ij`` over all joints, with the
    object's desired acceleration as an equality that gives way only when the torque limits
    cannot meet it.

    Its fast path (:class:`~coop_qp.controllers.fast_minimax.FastMinimax`) derives the
    minimax QP from the ``qp`` controller's compiled build; ``fast_path`` names it and
    ``fast_path_refusal`` says why not where it does not cover the configuration."""

    name = "qp_minimax"
    variant = Variant.MINIMAX
    params_type = MinimaxQPParams

    def __init__(
        self, team: Team, trajectory: Trajectory, params: MinimaxQPParams | None = None
    ) -> None:
        super().__init__(team, trajectory, params)
        p = self.params
        # DAQP for every stage (solver = "auto"): the minimax QP is strictly convex by its
        # regularization (t included), and DAQP detects an infeasible hard QP in a few
        # active-set iterations where ProxQP ran hundreds (docs/performance.md). The budget
        # counts iterations at each solver's nominal cost: the same on any machine.
        hard, stages = stage_backends(p.solver, minimax=True)
        tolerances = Tolerances(eps_abs=p.eps_abs, max_iter=p.max_iter)
        self.backends = (hard, stages)

        def stage() -> QPSolver:
            solver = make_direct_solver(stages, tolerances)
            if p.solver is Backend.AUTO:  # where DAQP fails a stage, ProxQP tries it
                return FallbackSolver(solver, make_direct_solver(Backend.PROXQP, tolerances))
            return solver

        self.solver = RelaxingSolver(
            stage, lambda: make_direct_solver(hard, tolerances), iteration_budget=p.time_budget
        )
        refusal = fast_minimax_refusal(team, self.settings)
        if refusal is None and team.has_contacts:
            refusal = "friction grasps (cone rows and the wrench feedback)"
        if refusal is None and (self.params.wrench_feedback or 0.0) > 0:
            refusal = "the wrench feedback on welds"
        self.fast_path_refusal = refusal
        self.fast_path = None
        self.fast = None
        if refusal is None:
            self.fast = FastMinimax(
                team, trajectory, self.settings, self.point, self.Kp, self.Kd,
                self.internal_body, self.internal_rows, p.friction_compensation,
            )  # fmt: skip
            self.fast_path = FAST_MINIMAX_PATH
        self.reference_ticks = 0

    def compute(self, t: float, state: TeamState) -> ControlOutput:
        if isinstance(self.fast, FastMinimax):
            self.fast.weighted.trajectory = self.trajectory  # the one this controller follows now
        return super().compute(t, state)  # counts the ticks the readable builder computes


__all__ = ["MinimaxQPController", "MinimaxQPParams", "QPController", "QPParams"]
