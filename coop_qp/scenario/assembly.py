"""From a validated :class:`~coop_qp.scenario.task_file.Scenario` to the objects that run it:
the arms, the team (with the believed object), the initial joint configurations, the
trajectory and the controller."""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from coop_qp.allocators.registry import make_allocator
from coop_qp.arms.robot import Robot
from coop_qp.controllers.controller import Controller
from coop_qp.controllers.registry import check_allocator_use, controller_entry
from coop_qp.exceptions import ScenarioError, UnreachableGraspError
from coop_qp.models.rigid_object import RigidObject
from coop_qp.models.team import Team
from coop_qp.models.trajectory import Hold, MinimumJerk, SumOfSines, Trajectory
from coop_qp.scenario.ik import solve_ik
from coop_qp.scenario.task_file import SINE_AXES, Scenario


@dataclass
class Assembly:
    """Everything a run needs, built from a scenario."""

    scenario: Scenario
    arms: list[Robot]
    team: Team  # with the believed object
    q0: list[np.ndarray]
    trajectory: Trajectory
    controller: Controller
    params: Any  # the controller's parameter dataclass

    @property
    def truth(self) -> RigidObject:
        return self.scenario.object


def build_trajectory(scenario: Scenario) -> Trajectory:
    spec = scenario.trajectory
    start = scenario.object_pose.se3()
    if spec.type == "hold":
        return Hold(start)
    if spec.type == "min_jerk":
        assert spec.displacement is not None  # checked by the parser
        d = spec.displacement
        rotation = pin.log3(pin.rpy.rpyToMatrix(d.rpy))
        return MinimumJerk(start, d.xyz, rotation, spec.start, spec.time)
    amplitudes = np.zeros((6, len(spec.sines)))
    frequencies = np.ones((6, len(spec.sines)))
    for k, s in enumerate(spec.sines):
        amplitudes[SINE_AXES.index(s.axis), k] = s.amplitude
        frequencies[:, k] = s.frequency
    return SumOfSines(start, amplitudes, frequencies, ramp=spec.ramp)


IK_CACHE_SIZE = 64
"""Solutions kept per process: a campaign's trials differ in their draws, not in their grasps."""

_IK_CACHE: dict[tuple[object, ...], np.ndarray] = {}
_IK_LOCK = threading.Lock()  # the threads of one Dask worker share the cache


def cached_ik(robot: Robot, target: pin.SE3) -> np.ndarray:
    """:func:`~coop_qp.scenario.ik.solve_ik` from the arm's home, remembered in this process.

    The solve is a deterministic function of the arm (its definition, base, home and
    limits) and the target, which make the key (exact bytes), so a remembered solution is
    the one a fresh solve gives, bit for bit (tested); it saves a run of a sweep, stress or
    campaign worker its largest fixed cost after the imports. Returns a copy.
    """
    key = (robot.key(), np.asarray(target.homogeneous).tobytes())
    q = _IK_CACHE.get(key)
    if q is None:
        q = solve_ik(robot, target, robot.home)
        with _IK_LOCK:
            while len(_IK_CACHE) >= IK_CACHE_SIZE:
                _IK_CACHE.pop(next(iter(_IK_CACHE)))
            _IK_CACHE[key] = q.copy()
    return q.copy()


def initial_configuration(scenario: Scenario, arms: list[Robot]) -> list[np.ndarray]:
    """q0 of every arm: given in the task, or solved by IK from the grasp."""
    path = scenario.path or "<task>"
    obj_pose = scenario.object_pose.se3()
    out = []
    for k, (spec, robot) in enumerate(zip(scenario.arms, arms, strict=True)):
        target = obj_pose * spec.grasp.se3()
        if spec.q0 is not None:
            if spec.q0.shape != (robot.nv,):
                raise ScenarioError(
                    path,
                    f"robots[{k}].q0",
                    f"needs {robot.nv} values for a {spec.model}, got {spec.q0.size}.",
                )
            miss = robot.frame_pose(spec.q0).actInv(target)
            if (
                np.linalg.norm(miss.translation) > 1e-4
                or np.linalg.norm(pin.log3(miss.rotation)) > 1e-3
            ):
                raise ScenarioError(
                    path,
                    f"robots[{k}].q0",
                    f"puts the hand {np.linalg.norm(miss.translation) * 1e3:.1f} mm and "
                    f"{np.linalg.norm(pin.log3(miss.rotation)):.3f} rad away from the grasp; "
                    f"remove q0 to solve it by IK, or fix the grasp.",
                )
            out.append(spec.q0.copy())
            continue
        try:
            out.append(cached_ik(robot, target))
        except UnreachableGraspError as exc:
            raise ScenarioError(path, f"robots[{k}].grasp", str(exc)) from exc
    return out


def assemble(
    scenario: Scenario, controller: str | None = None, allocator: str | None = None
) -> Assembly:
    """Build arms, team, q0, trajectory and controller; names override the task's.

    Another controller than the task's runs with its own defaults, not the task's gains
    (``qp`` and ``qp_minimax`` share a parameter class but not their tuning).

    The task file's ``allocator`` is kept for a controller that uses none (it serves when
    another controller is chosen); an explicit ``allocator`` for such a controller is an error.

    Raises:
        UnknownNameError: ``controller`` or ``allocator`` is not a registered name.
        AllocatorNotUsedError: ``allocator`` is given and the controller uses no allocator.
        ScenarioError: the task cannot be assembled (an unreachable grasp, a bad ``q0``).
    """
    spec = scenario.controller
    ctype = controller or spec.type
    entry = controller_entry(ctype)
    check_allocator_use(ctype, allocator)
    if ctype == "adaptive" and any(a.pad is not None for a in scenario.arms):
        # Its internal-force law and its closed-chain model assume rigid grasps; on pads it
        # was measured to diverge within the settling (README, "Friction grasps").
        raise ScenarioError(
            scenario.path or "<task>",
            "controller.type",
            "the adaptive controller assumes rigid (weld) grasps; this task holds the object "
            "by friction pads. Use qp, qp_minimax or augmented_object.",
        )
    params = spec.params if ctype == spec.type else entry.params()
    alloc = make_allocator(allocator or spec.allocator) if entry.uses_allocator else None
    arms = [Robot(a.model, a.base.se3(), a.name) for a in scenario.arms]
    believed = RigidObject(size=scenario.object.size, inertial=scenario.belief)
    team = Team(
        arms, believed, [a.grasp.se3() for a in scenario.arms], [a.pad for a in scenario.arms]
    )
    q0 = initial_configuration(scenario, arms)
    trajectory = build_trajectory(scenario)
    ctrl = entry.build(team, trajectory, alloc, params)
    return Assembly(scenario, arms, team, q0, trajectory, ctrl, params)
