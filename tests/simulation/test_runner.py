"""The closed loop's recorder: the log holds exactly what MuJoCo was in, what the controller
saw and what it returned, although the loop copies each array once per step."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from coop_qp.api import make_scene
from coop_qp.controllers.controller import Controller, ControlOutput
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
