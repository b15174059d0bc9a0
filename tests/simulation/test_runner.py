"""The closed loop: its recorder holds exactly what MuJoCo was in, what the controller saw
and what it returned, although the loop copies each array once per step; and its record of
which code computed the ticks (compiled path or reference)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from coop_qp.api import make_scene, run
from coop_qp.controllers.controller import NO_COMPILED_PATH, Controller, ControlOutput
from coop_qp.kernels import JIT
from coop_qp.metrics import compute_metrics, path_notice
from coop_qp.models.team import TeamState
from coop_qp.scenario.assembly import assemble
from coop_qp.scenario.task_file import load_scenario
from coop_qp.simulation.mujoco_scene import Scene
from coop_qp.simulation.runner import LoopSettings, quaternion_matrices, run_closed_loop


def test_quaternion_matrices_equal_pinocchios() -> None:
    """The log's rotation of each (unnormalized) quaternion equals Pinocchio's normalized
    quaternion's matrix to 1e-15."""
    rng = np.random.default_rng(5)
    quat = rng.normal(size=(50, 4)) * rng.uniform(0.5, 2.0, size=(50, 1))
    ours = quaternion_matrices(quat)
    for q, R in zip(quat, ours, strict=True):
        ref = pin.Quaternion(*q).normalized().matrix()
        assert np.max(np.abs(R - ref)) < 1e-15


class _Spy(Controller):
    """The task's controller, with a record of what each tick saw (copies) and returned,
    and of MuJoCo's own state at that tick (read from the scene, not from the runner)."""

    def __init__(self, inner: Controller, scene: Scene) -> None:
        self.inner, self.scene = inner, scene
        self.name = inner.name
        self.seen: list[dict[str, object]] = []

    def reset(self, state: TeamState) -> None:
        self.inner.reset(state)

    def compute(self, t: float, state: TeamState) -> ControlOutput:
        out = self.inner.compute(t, state)
        sc = self.scene
        self.seen.append(
            {
                "t": t,
                "q": [q.copy() for q in state.q],
                "qd": [qd.copy() for qd in state.qd],
                "wrenches": np.array(state.grasp_wrenches, copy=True),
                "mj_q": [sc.arm_state(i)[0] for i in range(len(sc.arms))],
                "mj_qd": [sc.arm_state(i)[1] for i in range(len(sc.arms))],
                "pose": sc.object_pose().homogeneous.copy(),
                "tau": [tau.copy() for tau in out.torques],
                "desired": out.reference.pose.homogeneous.copy(),
            }
        )
        return out


@pytest.mark.parametrize("task", ["two_panda_box", "three_arm_box"])
def test_the_log_is_what_mujoco_and_the_controller_had(task: str) -> None:
    """Per tick: the log's q, qd equal MuJoCo's (read through the scene) and the
    controller's input; its object pose equals the scene's to 1e-15; its torques and
    desired pose are the controller's output; the wrenches logged after step k are the
    controller's input at tick k + 1; the actuators hold the last command."""
    a = assemble(load_scenario(task))
    scene = make_scene(a)
    spy = _Spy(a.controller, scene)
    log = run_closed_loop(scene, spy, a.q0, LoopSettings(0.05))
    assert log.status == "ok" and log.t.size == len(spy.seen) == 50
    for k, s in enumerate(spy.seen):
        assert log.t[k] == s["t"]
        for i in range(len(a.arms)):
            assert np.array_equal(log.q[i][k], s["q"][i])
            assert np.array_equal(log.q[i][k], s["mj_q"][i])
            assert np.array_equal(log.qd[i][k], s["mj_qd"][i])
            assert np.array_equal(log.qd[i][k], s["qd"][i])
            assert np.array_equal(log.tau[i][k], s["tau"][i])
        assert np.max(np.abs(log.object_pose[k] - s["pose"])) < 1e-15
        assert np.array_equal(log.desired_pose[k], s["desired"])
        if k > 0:
            assert np.array_equal(log.grasp_wrenches[k - 1], s["wrenches"])
    last = np.concatenate(spy.seen[-1]["tau"])
    assert np.array_equal(scene.data.ctrl[np.concatenate(scene.arm_actuators)], last)
    for x in (*log.q, *log.qd, *log.tau):
        assert x.flags.c_contiguous


def test_a_default_run_records_its_compiled_path_and_no_reference_tick():
    """The default task's run names its compiled path and counts no reference tick (without
    numba: no path, the reason, and every tick by the reference)."""
    m = run("two_panda_box", duration=0.05).metrics
    if JIT:
        assert (m.fast_path, m.fast_path_refusal, m.reference_ticks) == (
            "augmented_object",
            None,
            0,
        )
        assert path_notice(m) is None
    else:
        assert m.fast_path is None and "not compiled" in (m.fast_path_refusal or "")
        assert m.reference_ticks == m.ticks == 50


def test_a_declined_configuration_counts_every_tick_as_reference():
    """A configuration the compiled path does not cover (``qp_minimax`` on friction pads):
    no path, the reason, every tick of the run counted, and the notice says why and what a
    tick cost."""
    m = run("two_panda_pads", controller="qp_minimax", duration=0.04).metrics
    assert m.fast_path is None and m.reference_ticks == m.ticks == 40
    assert m.fast_path_refusal
    notice = path_notice(m)
    assert notice is not None and notice.startswith("no compiled path ran: ")
    assert f"{m.tick_time_median_us:.0f} us a tick (median) over 40 ticks" in notice


def test_ticks_the_compiled_path_declines_are_counted_for_this_run_only():
    """A compiled path that declines every third tick: the run counts exactly those ticks
    (not the ones the controller computed before the run), and the notice gives the share."""
    a = assemble(load_scenario("two_panda_box"))
    ctrl: Any = a.controller
    ctrl.reference_ticks = 7  # ticks of an earlier use of the same controller
    if ctrl.fast is not None:
        compiled = ctrl.fast.compute
        calls = [0]

        def every_third_declined(t: float, state: TeamState) -> Any:
            calls[0] += 1
            return None if calls[0] % 3 == 0 else compiled(t, state)

        ctrl.fast.compute = every_third_declined
    log = run_closed_loop(make_scene(a), ctrl, a.q0, LoopSettings(0.03), task="two_panda_box")
    m = compute_metrics(log)
    assert log.ticks == 30
    if JIT:
        assert log.fast_path == "augmented_object" and log.reference_ticks == 10
        assert path_notice(m) == (
            f"10 of 30 ticks ran the readable reference code: the compiled path augmented_object "
            f"declined them (an edge case such as a singular matrix); the run's ticks took "
            f"{m.tick_time_median_us:.0f} us a tick (median)."
        )
    else:
        assert log.fast_path is None and log.reference_ticks == 30


def test_a_controller_that_declares_no_path_is_reported_as_having_none():
    """A controller with the base class's defaults runs with no compiled path, the default
    reason, and zero counted reference ticks (it counts none of its own)."""
    a = assemble(load_scenario("two_panda_box"))
    inner = a.controller

    class Plain(Controller):
        name = "plain"

        def compute(self, t: float, state: TeamState) -> ControlOutput:
            return inner.compute(t, state)

    log = run_closed_loop(make_scene(a), Plain(), a.q0, LoopSettings(0.01), task="two_panda_box")
    assert (log.fast_path, log.fast_path_refusal, log.reference_ticks) == (
        None,
        NO_COMPILED_PATH,
        0,
    )
    assert path_notice(compute_metrics(log)) is not None
