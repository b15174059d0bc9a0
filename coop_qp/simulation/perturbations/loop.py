"""The perturbed closed loop: the one object the runner calls, through a few hooks.

The runner reads the true state from MuJoCo and hands it to :meth:`PerturbedLoop.sense`
(what the controllers read), asks :meth:`PerturbedLoop.runs` whether the controllers run
this step (else :meth:`PerturbedLoop.held` gives the command in force), gives each new
command to :meth:`PerturbedLoop.hold`, applies :meth:`PerturbedLoop.actuate`'s torques
instead of the commanded ones, calls :meth:`PerturbedLoop.disturb` before the step and
:meth:`PerturbedLoop.measure` after it. Every model is one of this package's modules; this
class only composes them and records what they did.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from coop_qp.controllers.controller import ControlOutput
from coop_qp.models.team import TeamState
from coop_qp.models.trajectory import Trajectory
from coop_qp.scenario.perturbations import Perturbations
from coop_qp.simulation.mujoco_scene import Scene
from coop_qp.simulation.perturbations.actuation import TorqueLoop
from coop_qp.simulation.perturbations.link_masses import LinkMassScaling
from coop_qp.simulation.perturbations.pushes import PushSchedule
from coop_qp.simulation.perturbations.seeds import RandomStreams
from coop_qp.simulation.perturbations.sensing import JointSensor, WrenchSensor
from coop_qp.simulation.perturbations.timing import CommandChannel

APPLIED_TORQUE = "perturbation_applied_torque"
"""Run-log series (T, sum n_i): the torque MuJoCo's actuators applied [N m] (after the
command's delay, the torque loop and the actuators' saturation), arms stacked."""
PUSH_FORCE = "push_force_N"  # (T, 3) [N], world axes
PUSH_TORQUE = "push_torque_Nm"  # (T, 3) [N m] about push_point_m, world axes
PUSH_POINT = "push_point_m"  # (T, 3) [m] world; NaN when no push acts


class PerturbedLoop:
    """The sensing, timing, actuation and push models of one run, and their record.

    Args:
        params: the models' parameters (``[perturbations]``).
        streams: the run's random streams (:class:`RandomStreams`).
        scene: the MuJoCo scene (its arms' link masses are scaled here when asked).
        ticks: the run's length [steps] (the record is preallocated).
        reference: the task's trajectory, for the desired pose of a step where the
            controllers do not run (None: the one of their last run).
    """

    def __init__(
        self,
        params: Perturbations,
        streams: RandomStreams,
        scene: Scene,
        ticks: int,
        reference: Trajectory | None = None,
    ) -> None:
        self.params = params
        self.streams = streams
        self.scene = scene
        dt = float(scene.model.opt.timestep)
        sizes = [a.nv for a in scene.arms]
        self.links = (
            LinkMassScaling.draw(scene, params.link_mass_error, streams["link_masses"])
            if params.link_mass_error > 0
            else None
        )
        if self.links is not None:
            self.links.apply(scene)
        self.joints = JointSensor(params, dt, sizes, streams["joint_sensing"])
        self.wrenches = WrenchSensor(params, streams["wrench_sensing"])
        self.channel: CommandChannel[tuple[np.ndarray, ...]] = CommandChannel(
            params, streams["jitter"]
        )
        self.torques = TorqueLoop(
            params,
            dt,
            [a.limits.torque for a in scene.arms],
            streams["torque_noise"],
            streams["torque_ripple"],
        )
        self.pushes = PushSchedule(params.pushes, dt)
        self.reference = reference
        self._last: tuple[ControlOutput, float] | None = None
        self.applied = np.full((ticks, sum(sizes)), np.nan)
        self.push_arrays = (
            {k: np.full((ticks, 3), np.nan) for k in (PUSH_FORCE, PUSH_TORQUE, PUSH_POINT)}
            if self.pushes.active
            else {}
        )

    # -- hooks of the runner ------------------------------------------------------------

    def sense(self, state: TeamState) -> TeamState:
        """What the controllers read for the true ``state`` of this step."""
        q, qd = state.q, state.qd
        if self.joints.active:
            q, qd = self.joints.read(state.q, state.qd)
        return TeamState(q=q, qd=qd, grasp_wrenches=self.wrenches.read(state.grasp_wrenches))

    def runs(self, k: int) -> bool:
        """Whether the controllers run at step ``k``."""
        return self.channel.runs(k)

    def hold(self, k: int, out: ControlOutput, seconds: float) -> None:
        """The controllers' new command of step ``k`` (computed in ``seconds``)."""
        self._last = (out, seconds)
        self.channel.send(k, out.torques)

    def held(self, t: float) -> tuple[ControlOutput, float]:
        """The command in force at a step where the controllers do not run, its reference
        that of time ``t`` [s], and the time of the controller call that computed it [s]."""
        if self._last is None:
            raise RuntimeError("the controllers have not run yet")
        out, seconds = self._last
        reference = self.reference(t) if self.reference is not None else out.reference
        return ControlOutput(out.torques, reference, out.info), seconds

    def actuate(self, k: int, q: Sequence[np.ndarray]) -> tuple[np.ndarray, ...]:
        """The torques to apply at step ``k`` [N m] per arm, for the true positions ``q``."""
        command = self.channel.receive(k)
        return self.torques.apply(command, q) if self.torques.active else command

    def disturb(self, k: int) -> None:
        """Set the pushes of step ``k`` on the object (before the step)."""
        if not self.pushes.active:
            return
        push = self.pushes.apply(k, self.scene)
        if push is not None:
            self.push_arrays[PUSH_FORCE][k] = push.force
            self.push_arrays[PUSH_TORQUE][k] = push.torque
            self.push_arrays[PUSH_POINT][k] = push.point
        else:
            self.push_arrays[PUSH_FORCE][k] = 0.0
            self.push_arrays[PUSH_TORQUE][k] = 0.0

    def measure(self, k: int) -> None:
        """Record what MuJoCo's actuators applied during step ``k`` (after the step)."""
        force = self.scene.data.actuator_force
        self.applied[k] = np.concatenate([force[ids] for ids in self.scene.arm_actuators])

    def notify(self, observer: object, k: int) -> None:
        """Give an observer with ``on_push(point, force)`` the push of step ``k`` (point [m]
        world, NaN when none acts; force [N] world axes), before its ``on_tick``."""
        on_push = getattr(observer, "on_push", None)
        if on_push is None or not self.pushes.active:
            return
        on_push(self.push_arrays[PUSH_POINT][k], self.push_arrays[PUSH_FORCE][k])

    # -- the record ---------------------------------------------------------------------

    def arrays(self, done: int) -> dict[str, np.ndarray]:
        """The per-step series of the first ``done`` steps, for the run log's ``extra``."""
        out = {APPLIED_TORQUE: self.applied[:done]}
        out.update({k: v[:done] for k, v in self.push_arrays.items()})
        return out

    def report(self, belief: dict[str, Any] | None = None) -> dict[str, Any]:
        """What world the run was measured in: the parameters, the seed and the drawn values.

        Args:
            belief: the drawn belief (:func:`coop_qp.simulation.perturbations.perturb_belief`),
                if any.
        """
        delays = np.array(self.channel.delays, dtype=float)
        drawn: dict[str, Any] = {}
        if belief is not None:
            drawn["belief"] = belief
        if self.links is not None:
            drawn["link_mass_factors"] = self.links.to_dict()
        if self.torques.ripple > 0:
            drawn["torque_ripple_phase_rad"] = self.torques.phase.tolist()
        if self.channel.jitter:
            drawn["command_delay_ticks"] = {
                "min": float(delays.min()) if delays.size else None,
                "mean": float(delays.mean()) if delays.size else None,
                "max": float(delays.max()) if delays.size else None,
            }
        if self.pushes.active:
            dt = float(self.scene.model.opt.timestep)
            drawn["pushes"] = [
                {"start_tick": k0, "ticks": n, "impulse_Ns": (p.force_N * n * dt).tolist()}
                for p, (k0, n) in zip(self.pushes.pushes, self.pushes.windows, strict=True)
            ]
        return {
            "params": self.params.to_dict(),
            **self.streams.describe(),
            "drawn": drawn,
        }
