"""Shared helpers of the perturbation tests: a short closed loop with a recording controller."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from typing import Any

import numpy as np

from coop_qp.api import make_scene
from coop_qp.controllers.controller import Controller, ControlOutput
from coop_qp.models.team import TeamState
from coop_qp.scenario.assembly import assemble
from coop_qp.scenario.task_file import find_task, parse_scenario, tick_count
from coop_qp.simulation.log import RunLog
from coop_qp.simulation.mujoco_scene import Scene
from coop_qp.simulation.perturbations import PerturbedLoop, RandomStreams, perturb_belief
from coop_qp.simulation.runner import LoopSettings, run_closed_loop


class Recording(Controller):
    """A controller that records what it reads (the measured state) and delegates."""

    def __init__(self, inner: Controller) -> None:
        self.inner = inner
        self.name = inner.name
        self.t: list[float] = []
        self.q: list[np.ndarray] = []
        self.qd: list[np.ndarray] = []
        self.wrenches: list[np.ndarray] = []

    def reset(self, state: TeamState) -> None:
        self.inner.reset(state)

    def compute(self, t: float, state: TeamState) -> ControlOutput:
        self.t.append(t)
        self.q.append(np.concatenate(state.q))
        self.qd.append(np.concatenate(state.qd))
        assert state.grasp_wrenches is not None
        self.wrenches.append(np.array(state.grasp_wrenches))
        return self.inner.compute(t, state)


@dataclass
class RecordedRun:
    log: RunLog
    seen: Recording
    world: PerturbedLoop
    scene: Scene

    @property
    def q(self) -> np.ndarray:
        """(T, n) the true joint positions of the log, arms stacked [rad]."""
        return np.concatenate(self.log.q, axis=1)

    @property
    def qd(self) -> np.ndarray:
        return np.concatenate(self.log.qd, axis=1)

    @property
    def tau(self) -> np.ndarray:
        return np.concatenate(self.log.tau, axis=1)


def task_data(task: str = "two_panda_box", **perturbations: Any) -> dict[str, Any]:
    data = tomllib.loads(find_task(task).read_text())
    data["perturbations"] = perturbations
    return data


def run_recorded(
    duration: float = 0.3, task: str = "two_panda_box", **perturbations: Any
) -> RecordedRun:
    """The task in closed loop with ``[perturbations]`` = ``perturbations``, composed as
    :func:`coop_qp.run` composes it, the controller's readings recorded."""
    scenario = parse_scenario(task_data(task, **perturbations), "test.toml")
    streams = RandomStreams.from_seed(scenario.perturbations.seed)
    scenario, _ = perturb_belief(scenario, streams)
    assembly = assemble(scenario)
    scene = make_scene(assembly)
    world = PerturbedLoop(
        scenario.perturbations,
        streams,
        scene,
        tick_count(duration, scenario.dt),
        reference=assembly.trajectory,
    )
    seen = Recording(assembly.controller)
    log = run_closed_loop(
        scene, seen, assembly.q0, LoopSettings(duration=duration), perturbations=world
    )
    assert log.status == "ok", log.status
    return RecordedRun(log, seen, world, scene)
