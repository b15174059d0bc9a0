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

from coop_qp.controllers.controller import NO_COMPILED_PATH, Controller, ControlOutput
from coop_qp.exceptions import CoopQPError, InputError
from coop_qp.models.grasp import split_wrenches
from coop_qp.models.team import TeamState
from coop_qp.simulation.contact_monitor import ContactMonitor
from coop_qp.simulation.fast_readout import StepMeasurements, step_readout_for
from coop_qp.simulation.log import ArmRecord, RunLog
from coop_qp.simulation.mujoco_scene import Scene
from coop_qp.simulation.observer import Progress, RunObserver
from coop_qp.simulation.perturbations.loop import PerturbedLoop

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
    perturbations: PerturbedLoop | None = None,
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
        perturbations: the sensing, timing, actuation and push models
            (:mod:`coop_qp.simulation.perturbations`); None: the ideal loop. The log's
            ``q``, ``qd`` are the true states, ``tau`` the commands in force.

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
    rec = _Recorder(scene, ticks)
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
        monitor, failure = _settle_grasp(scene, controller, settings, ticks)
        if failure is not None:
            status, ticks = failure, 0
        wrenches = scene.grasp_wrenches()
    done = 0
    reference_before = int(getattr(controller, "reference_ticks", 0))
    data = scene.data
    world = perturbations
    watched = bool(observers) or progress is not None or monitor is not None
    for k in range(ticks):
        t = float(data.time)
        # The state of this tick goes straight into the recorder's rows (written once, so
        # the controller may keep them); the controller sees views of them.
        q_arms, qd_arms = rec.read_state(k, t)
        state = TeamState(q=q_arms, qd=qd_arms, grasp_wrenches=wrenches)
        if world is not None:
            state = world.sense(state)
        held = world.held(t) if world is not None and not world.runs(k) else None
        start = time.perf_counter()
        try:
            out = controller.compute(t, state) if held is None else held[0]
        except CoopQPError as exc:
            status = f"controller failed at t = {t:.4f} s: {exc}"
            break
        except (Exception, SystemExit) as exc:  # noqa: BLE001 - a plugin's code may raise anything
            status = f"controller failed at t = {t:.4f} s: {strategy_exception(exc)}"
            break
        rec.tick_time[k] = time.perf_counter() - start if held is None else held[1]
        if world is not None and held is None:
            world.hold(k, out, rec.tick_time[k])
        torques = out.torques
        if not rec.command(k, torques):
            status = f"controller returned non-finite torques at t = {t:.4f} s"
            break
        if world is None:
            rec.apply(k)
        else:
            scene.set_torques(world.actuate(k, list(q_arms)))
            world.disturb(k)
        scene.step()
        if world is not None:
            world.measure(k)

        # The constraint forces of this step act between the state of this tick and the next.
        wrenches, internal = rec.wrenches[k], rec.internal[k]
        if fast is not None:
            meas = fast.read(wrenches, internal)
        else:
            meas = measure_step(scene)
            wrenches[:], internal[:] = meas.wrenches, meas.internal
        if not meas.wrenches_finite:
            status = f"diverged at t = {scene.time:.4f} s: non-finite weld wrenches"
            break
        rec.record(k, out)
        done = k + 1
        if watched:
            if monitor is not None:
                monitor.record(k, wrenches)
            if observers:
                pose = rec.pose_se3(k)
                for obs in observers:
                    if monitor is not None and hasattr(obs, "on_contacts"):
                        obs.on_contacts(monitor.pyramid_friction, *monitor.views(k))
                    if perturbations is not None:
                        perturbations.notify(obs, k)
                    obs.on_tick(t, list(q_arms), pose, wrenches, internal, torques, limits)
            if progress is not None:
                progress.update(1)
        failure = _failure(scene, meas, settings)
        if failure is None and monitor is not None:
            lost = monitor.lost(k, settings.max_slip, settings.max_slip_rot)
            failure = None if lost is None else f"grasp_lost at t = {scene.time:.4f} s: {lost}"
        if failure is not None:
            status = failure
            break

    for obs in observers:
        obs.on_end(status)
    if monitor is not None:
        rec.extra.update(monitor.arrays(done))
    if perturbations is not None:
        rec.extra.update(perturbations.arrays(done))
    log = rec.log(scene, grasps, done, status, task, controller.name, allocator)
    # Which code computed the ticks (a controller without the attributes: none compiled).
    log.fast_path = getattr(controller, "fast_path", None)
    log.fast_path_refusal = getattr(controller, "fast_path_refusal", NO_COMPILED_PATH)
    log.reference_ticks = int(getattr(controller, "reference_ticks", 0)) - reference_before
    return log


def _settle_grasp(
    scene: Scene, controller: Controller, settings: LoopSettings, ticks: int
) -> tuple[ContactMonitor, str | None]:
    """Friction grasps: press the pads with the object on its fixture, then hold it on the
    pads alone, before the task's clock starts at 0; the monitor of the pads' slip (whose
    reference is the pressed pads) and a failure status, or None."""
    settle_time = SETTLE_TIME if settings.settle is None else settings.settle
    pressed = 0.5 * settle_time
    scene.data.time = -settle_time
    failure = None
    try:
        settle(scene, controller, pressed, fixture=True)
        # The pressed pads are the reference of the slip: a box that falls out of its
        # pads while settling has lost its grasp at t = 0.
        monitor = ContactMonitor(scene, ticks)
        settle(scene, controller, settle_time - pressed, fixture=False)
    except CoopQPError as exc:
        failure = f"controller failed while settling the grasp: {exc}"
        monitor = ContactMonitor(scene, 0)
    except (Exception, SystemExit) as exc:  # noqa: BLE001 - a plugin's code may raise anything
        failure = f"controller failed while settling the grasp: {strategy_exception(exc)}"
        monitor = ContactMonitor(scene, 0)
    scene.data.time = 0.0
    return monitor, failure


def strategy_exception(exc: BaseException) -> str:
    """What a controller or allocator raised that is not an error of coop_qp (third-party
    code, or a call of ``sys.exit``), for the ``controller_failed`` status."""
    if isinstance(exc, SystemExit):
        return f"the controller or its allocator called sys.exit({exc.code!r})"
    return f"the controller or its allocator raised {type(exc).__name__}: {exc}"


def _failure(scene: Scene, meas: StepMeasurements, settings: LoopSettings) -> str | None:
    """The divergence this step shows (non-finite state, runaway joint, torn weld), or None."""
    if not meas.state_finite:
        return f"diverged at t = {scene.time:.4f} s: non-finite state"
    if meas.speed > settings.max_joint_speed:
        return f"diverged at t = {scene.time:.4f} s: joint speed {meas.speed:.1f} rad/s"
    if meas.violation > settings.max_weld_violation:
        return f"diverged at t = {scene.time:.4f} s: weld residual {meas.violation:.3g}"
    return None


def _indices(parts: Sequence[np.ndarray]) -> slice | np.ndarray:
    """The concatenated indices, as a slice where they are contiguous (a cheaper copy)."""
    idx = np.concatenate(parts).astype(np.int64)
    if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0] + idx.size))
    return idx


def quaternion_matrices(quat: np.ndarray) -> np.ndarray:
    """(T, 3, 3) rotation matrices of (T, 4) quaternions ``(w, x, y, z)`` (normalized here,
    as :meth:`Scene.object_pose`)."""
    q = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    R = np.empty((q.shape[0], 3, 3))
    R[:, 0, 0] = 1 - 2 * (y * y + z * z)
    R[:, 0, 1] = 2 * (x * y - w * z)
    R[:, 0, 2] = 2 * (x * z + w * y)
    R[:, 1, 0] = 2 * (x * y + w * z)
    R[:, 1, 1] = 1 - 2 * (x * x + z * z)
    R[:, 1, 2] = 2 * (y * z - w * x)
    R[:, 2, 0] = 2 * (x * z - w * y)
    R[:, 2, 1] = 2 * (y * z + w * x)
    R[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return R


class _Recorder:
    """The run's time series, preallocated for ``ticks`` and cut to the ticks done.

    The arms' joint states and commands are stored stacked (one row per tick, the arms'
    columns side by side) and read from / written to MuJoCo's arrays in one copy each;
    the object's pose is stored as MuJoCo's position and quaternion and turned into
    matrices once, for the log. No Python object is made per tick but the state's views.
    """

    def __init__(self, scene: Scene, ticks: int) -> None:
        arms = scene.arms
        n = len(arms)
        self.scene = scene
        self.data = scene.data
        self.ticks = ticks
        sizes = [a.nv for a in arms]
        self.bounds = np.cumsum([0, *sizes])
        self.qpos_index = _indices(scene.arm_qpos)
        self.qvel_index = _indices(scene.arm_dofs)
        self.ctrl_index = _indices(scene.arm_actuators)
        a = scene.object_qpos
        self.object_index = slice(a, a + 7)
        total = int(self.bounds[-1])
        self.t = np.zeros(ticks)
        self.q = np.zeros((ticks, total))
        self.qd = np.zeros((ticks, total))
        self.tau = np.zeros((ticks, total))
        self.object_qpos = np.zeros((ticks, 7))
        self.desired = np.zeros((ticks, 4, 4))
        self.wrenches = np.zeros((ticks, n, 6))
        self.internal = np.zeros((ticks, n, 6))
        self.tick_time = np.zeros(ticks)
        self.extra: dict[str, np.ndarray] = {}

    def _split(self, row: np.ndarray) -> tuple[np.ndarray, ...]:
        b = self.bounds
        return tuple(row[b[i] : b[i + 1]] for i in range(b.size - 1))

    def read_state(self, k: int, t: float) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
        """Tick ``k``: MuJoCo's joint state and object pose into the rows; the per-arm
        views of the rows (q [rad], qd [rad/s])."""
        d = self.data
        self.t[k] = t
        self.q[k] = d.qpos[self.qpos_index]
        self.qd[k] = d.qvel[self.qvel_index]
        self.object_qpos[k] = d.qpos[self.object_index]
        return self._split(self.q[k]), self._split(self.qd[k])

    def command(self, k: int, torques: Sequence[np.ndarray]) -> bool:
        """Store the commanded torques [N m] of tick ``k``; False if any is not finite."""
        row = self.tau[k]
        b = self.bounds
        for i, tau in enumerate(torques):
            row[b[i] : b[i + 1]] = tau
        return bool(np.isfinite(row).all())

    def apply(self, k: int) -> None:
        """The torques of tick ``k`` to MuJoCo's actuators."""
        self.data.ctrl[self.ctrl_index] = self.tau[k]

    def pose_se3(self, k: int) -> pin.SE3:
        """The object's pose at tick ``k`` (for the observers), as :meth:`Scene.object_pose`."""
        x = self.object_qpos[k]
        return pin.SE3(pin.Quaternion(*x[3:]).normalized().matrix(), x[:3].copy())

    def record(self, k: int, out: ControlOutput) -> None:
        """Tick ``k``: the reference and the controller's extra series."""
        ref = out.reference.pose
        self.desired[k, :3, :3] = ref.rotation
        self.desired[k, :3, 3] = ref.translation
        self.desired[k, 3, 3] = 1.0
        for key, value in out.info.items():
            dest = self.extra.get(key)
            if dest is None:
                arr = np.atleast_1d(np.asarray(value, dtype=float))
                dest = self.extra[key] = np.full((self.ticks, *arr.shape), np.nan)
            shape = np.shape(value)
            if shape == dest.shape[1:] or (shape == () and dest.shape[1:] == (1,)):
                dest[k] = value

    def log(
        self,
        scene: Scene,
        grasps: Sequence[pin.SE3],
        done: int,
        status: str,
        task: str,
        controller: str,
        allocator: str,
    ) -> RunLog:
        """The :class:`RunLog` of the first ``done`` ticks."""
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
            for a, g in zip(scene.arms, grasps, strict=True)
        ]
        b = self.bounds
        arms = range(b.size - 1)
        pose = np.zeros((done, 4, 4))
        pose[:, :3, :3] = quaternion_matrices(self.object_qpos[:done, 3:])
        pose[:, :3, 3] = self.object_qpos[:done, :3]
        pose[:, 3, 3] = 1.0
        return RunLog(
            task=task,
            controller=controller,
            allocator=allocator,
            arms=records,
            object_size=scene.object.size.copy(),
            object_mass=scene.object.mass,
            object_com=scene.object.com.copy(),
            object_inertia=scene.object.inertia.copy(),
            t=self.t[:done],
            q=[np.ascontiguousarray(self.q[:done, b[i] : b[i + 1]]) for i in arms],
            qd=[np.ascontiguousarray(self.qd[:done, b[i] : b[i + 1]]) for i in arms],
            tau=[np.ascontiguousarray(self.tau[:done, b[i] : b[i + 1]]) for i in arms],
            object_pose=pose,
            desired_pose=self.desired[:done],
            grasp_wrenches=self.wrenches[:done],
            internal_wrenches=self.internal[:done],
            tick_time=self.tick_time[:done],
            extra={k: v[:done] for k, v in self.extra.items()},
            status=status,
        )


def _hand_poses(scene: Scene) -> list[pin.SE3]:
    """Hand frame placements in MuJoCo at the current state."""
    out = []
    for i, robot in enumerate(scene.arms):
        q, _ = scene.arm_state(i)
        out.append(robot.frame_pose(q))
    return out
