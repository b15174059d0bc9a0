"""The closed loop: MuJoCo steps, the controller is called at every step.

The runner reads joint states (and the weld wrenches, as wrist force sensors) from MuJoCo,
calls whatever controller it is given, applies the torques, steps, and records what
happened. It never imports a controller class. A run that diverges, or a controller that
cannot invert its model, ends with a status that says so and the log up to that tick.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from coop_qp.controllers.controller import Controller
from coop_qp.exceptions import CoopQPError, InputError
from coop_qp.models.grasp import split_wrenches
from coop_qp.models.team import TeamState
from coop_qp.simulation.contact_monitor import ContactMonitor
from coop_qp.simulation.fast_readout import StepMeasurements, step_readout_for
from coop_qp.simulation.log import ArmRecord, RunLog
from coop_qp.simulation.mujoco_scene import Scene
from coop_qp.simulation.observer import Progress, RunObserver

MAX_JOINT_SPEED = 50.0  # [rad/s] beyond this a run is declared diverged
MAX_WELD_VIOLATION = 0.02  # [m or rad]
MAX_SLIP = 0.005  # [m] a pad that slid this far on the object has lost its grasp
MAX_SLIP_ROT = 0.05  # [rad]
SETTLE_TIME = 0.6  # [s] friction grasps: pressed on the fixture for half, then on their own


@dataclass(frozen=True)
class LoopSettings:
    """How long to run and what to declare as divergence or a lost grasp.

    ``settle`` [s] (friction grasps only): before the task's clock starts, the controller
    holds the start pose for this long, the object on a fixture for the first half (the
    pads are pressed to their squeeze), on its pads alone for the second; None: 0.6 s
    with pads, 0 with welds only.
    """

    duration: float  # [s]
    max_joint_speed: float = MAX_JOINT_SPEED
    max_weld_violation: float = MAX_WELD_VIOLATION
    max_slip: float = MAX_SLIP  # [m]
    max_slip_rot: float = MAX_SLIP_ROT  # [rad]
    settle: float | None = None


def settle(scene: Scene, controller: Controller, time: float, fixture: bool) -> None:
    """Run the controller at the reference of t = 0 for ``time`` [s] from the scene's clock
    (negative: the settling happens before the task starts), the object on the fixture or
    on its pads alone (:class:`LoopSettings`). The controller sees the clock, capped at 0
    (every trajectory holds its start pose before 0), so its integrators run."""
    dt = scene.model.opt.timestep
    scene.set_fixture(fixture)
    scene.forward()
    n = len(scene.arms)
    wrenches = scene.grasp_wrenches()
    for _ in range(int(round(time / dt))):
        states = [scene.arm_state(i) for i in range(n)]
        state = TeamState(
            q=tuple(s[0] for s in states), qd=tuple(s[1] for s in states), grasp_wrenches=wrenches
        )
        out = controller.compute(min(scene.time, 0.0), state)
        scene.set_torques(out.torques)
        scene.step()
        wrenches = scene.grasp_wrenches()


def _se3_matrix(p: pin.SE3) -> np.ndarray:
    return np.asarray(p.homogeneous)


def measure_step(scene: Scene) -> StepMeasurements:
    """The readable per-step read-out: weld wrenches, grasp points, their non-squeezing
    split (skipped for non-finite wrenches) and the divergence figures."""
    wrenches = scene.grasp_wrenches()
    points = scene.grasp_points()
    finite = bool(np.all(np.isfinite(wrenches)))
    internal = (
        split_wrenches(wrenches, points).internal if finite else np.full_like(wrenches, np.nan)
    )
    d = scene.data
    return StepMeasurements(
        wrenches=wrenches,
        points=points,
        internal=internal,
        wrenches_finite=finite,
        state_finite=bool(np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))),
        speed=max(float(np.max(np.abs(d.qvel[dofs]))) for dofs in scene.arm_dofs),
        violation=scene.weld_violation(),
    )


def run_closed_loop(
    scene: Scene,
    controller: Controller,
    q0: Sequence[np.ndarray],
    settings: LoopSettings,
    task: str = "",
    allocator: str = "",
    observers: Sequence[RunObserver] = (),
    progress: Progress | None = None,
    fast_readout: bool = True,
) -> RunLog:
    """Simulate with ``controller`` in the loop at every MuJoCo step.

    Args:
        scene: the MuJoCo scene (its object pose is the initial one).
        controller: computes the torques from the state arrays.
        q0: initial joint positions per arm [rad].
        settings: duration and divergence thresholds.
        observers: objects with ``on_start``, ``on_tick``, ``on_end`` (e.g. the live viewer).
        progress: an object with ``update(n)`` (e.g. a tqdm bar), or None.
        fast_readout: the compiled per-step read-out where it covers the scene
            (:mod:`coop_qp.simulation.fast_readout`); False: the readable one
            (:func:`measure_step`), same numbers to 1e-12 (tested).

    Returns:
        The log of every completed tick; ``status`` is "ok" or says what went wrong.
    """
    arms = scene.arms
    n = len(arms)
    obj_pose0 = scene.object_pose()
    for i, q in enumerate(q0):
        scene.set_arm_state(i, q)
    scene.set_object_pose(obj_pose0)
    scene.forward()
    dt = scene.model.opt.timestep
    ticks = int(round(settings.duration / dt))
    if ticks < 1:
        raise InputError(
            f"a run of {settings.duration!r} s at a step of {dt!r} s has no tick; give a "
            f"duration of at least one step."
        )
    grasps = [obj_pose0.actInv(scene_hand) for scene_hand in _hand_poses(scene)]

    t_log = np.zeros(ticks)
    q_log = [np.zeros((ticks, a.nv)) for a in arms]
    qd_log = [np.zeros((ticks, a.nv)) for a in arms]
    tau_log = [np.zeros((ticks, a.nv)) for a in arms]
    pose_log = np.zeros((ticks, 4, 4))
    desired_log = np.zeros((ticks, 4, 4))
    wrench_log = np.zeros((ticks, n, 6))
    internal_log = np.zeros((ticks, n, 6))
    tick_time = np.zeros(ticks)
    extra: dict[str, np.ndarray] = {}
    limits = [a.limits.torque for a in arms]

    for obs in observers:
        obs.on_start(arms, scene.object.size, grasps)

    status = "ok"
    fast = step_readout_for(scene) if fast_readout else None
    wrenches = scene.grasp_wrenches()
    state = TeamState(
        q=tuple(scene.arm_state(i)[0] for i in range(n)),
        qd=tuple(scene.arm_state(i)[1] for i in range(n)),
        grasp_wrenches=wrenches,
    )
    controller.reset(state)
    monitor = None
    if scene.has_contacts:
        settle_time = SETTLE_TIME if settings.settle is None else settings.settle
        pressed = 0.5 * settle_time
        scene.data.time = -settle_time
        try:
            settle(scene, controller, pressed, fixture=True)
            # The pressed pads are the reference of the slip: a box that falls out of its
            # pads while settling has lost its grasp at t = 0.
            monitor = ContactMonitor(scene, ticks)
            settle(scene, controller, settle_time - pressed, fixture=False)
        except CoopQPError as exc:
            status = f"controller failed while settling the grasp: {exc}"
            ticks = 0
            monitor = ContactMonitor(scene, ticks)
        scene.data.time = 0.0
        wrenches = scene.grasp_wrenches()
    done = 0
    for k in range(ticks):
        t = scene.time
        states = [scene.arm_state(i) for i in range(n)]
        pose = scene.object_pose()  # at t, like the joint states and the reference
        state = TeamState(
            q=tuple(s[0] for s in states), qd=tuple(s[1] for s in states), grasp_wrenches=wrenches
        )
        start = time.perf_counter()
        try:
            out = controller.compute(t, state)
        except CoopQPError as exc:
            status = f"controller failed at t = {t:.4f} s: {exc}"
            break
        tick_time[k] = time.perf_counter() - start
        torques = out.torques
        if not all(np.all(np.isfinite(tau)) for tau in torques):
            status = f"controller returned non-finite torques at t = {t:.4f} s"
            break
        scene.set_torques(torques)
        scene.step()

        # The constraint forces of this step act between the state of this tick and the next.
        meas = fast.read() if fast is not None else measure_step(scene)
        wrenches = meas.wrenches
        if not meas.wrenches_finite:
            status = f"diverged at t = {scene.time:.4f} s: non-finite weld wrenches"
            break
        t_log[k] = t
        for i in range(n):
            q_log[i][k], qd_log[i][k] = states[i]
            tau_log[i][k] = torques[i]
        pose_log[k] = _se3_matrix(pose)
        desired_log[k] = _se3_matrix(out.reference.pose)
        wrench_log[k] = wrenches
        internal_log[k] = meas.internal
        if monitor is not None:
            monitor.record(k, wrenches)
        for key, value in out.info.items():
            arr = np.atleast_1d(np.asarray(value, dtype=float))
            if key not in extra:
                extra[key] = np.full((ticks, *arr.shape), np.nan)
            if extra[key].shape[1:] == arr.shape:
                extra[key][k] = arr
        done = k + 1
        for obs in observers:
            if monitor is not None and hasattr(obs, "on_contacts"):
                obs.on_contacts(monitor.pyramid_friction, *monitor.views(k))
            obs.on_tick(t, [s[0] for s in states], pose, wrenches, meas.internal, torques, limits)
        if progress is not None:
            progress.update(1)

        if not meas.state_finite:
            status = f"diverged at t = {scene.time:.4f} s: non-finite state"
            break
        if meas.speed > settings.max_joint_speed:
            status = f"diverged at t = {scene.time:.4f} s: joint speed {meas.speed:.1f} rad/s"
            break
        if meas.violation > settings.max_weld_violation:
            status = f"diverged at t = {scene.time:.4f} s: weld residual {meas.violation:.3g}"
            break
        if monitor is not None:
            lost = monitor.lost(k, settings.max_slip, settings.max_slip_rot)
            if lost is not None:
                status = f"grasp_lost at t = {scene.time:.4f} s: {lost}"
                break

    for obs in observers:
        obs.on_end(status)
    if monitor is not None:
        extra.update(monitor.arrays(done))

    records = [
        ArmRecord(
            a.name,
            a.definition.name,
            _se3_matrix(a.base),
            _se3_matrix(g),
            a.limits.torque.copy(),
            a.limits.position_lower.copy(),
            a.limits.position_upper.copy(),
        )
        for a, g in zip(arms, grasps, strict=True)
    ]
    return RunLog(
        task=task,
        controller=controller.name,
        allocator=allocator,
        arms=records,
        object_size=scene.object.size.copy(),
        object_mass=scene.object.mass,
        object_com=scene.object.com.copy(),
        object_inertia=scene.object.inertia.copy(),
        t=t_log[:done],
        q=[x[:done] for x in q_log],
        qd=[x[:done] for x in qd_log],
        tau=[x[:done] for x in tau_log],
        object_pose=pose_log[:done],
        desired_pose=desired_log[:done],
        grasp_wrenches=wrench_log[:done],
        internal_wrenches=internal_log[:done],
        tick_time=tick_time[:done],
        extra={k: v[:done] for k, v in extra.items()},
        status=status,
    )


def _hand_poses(scene: Scene) -> list[pin.SE3]:
    """Hand frame placements in MuJoCo at the current state."""
    out = []
    for i, robot in enumerate(scene.arms):
        q, _ = scene.arm_state(i)
        out.append(robot.frame_pose(q))
    return out
