"""The pads' monitor: slip taken at one instant (against a recomputation from MuJoCo's own
kinematics), sliding on the friction limit detected by its rate, and the true-cone margin."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

import coop_qp
from coop_qp.api import make_scene
from coop_qp.scenario.assembly import assemble
from coop_qp.scenario.task_file import load_scenario
from coop_qp.simulation.contact_monitor import ContactMonitor, SlidingCheck

DATA = Path(__file__).parents[1] / "data"


def _pad_in_object(scene: coop_qp.simulation.mujoco_scene.Scene, i: int) -> np.ndarray:
    """Pad ``i``'s front face in the object frame, from MuJoCo's kinematics of qpos."""
    mujoco.mj_kinematics(scene.model, scene.data)
    d, g = scene.data, scene.pad_geoms[i]
    R = d.geom_xmat[g].reshape(3, 3)
    pad = scene.pads[i]
    assert pad is not None
    face = pin.SE3(R.copy(), d.geom_xpos[g] + R[:, 2] * (0.5 * pad.thickness))
    b = scene.object_body
    obj = pin.SE3(d.xmat[b].reshape(3, 3).copy(), d.xpos[b].copy())
    return np.asarray(obj.actInv(face).homogeneous)


@pytest.mark.slow
def test_slip_equals_a_recomputation_at_the_same_instant() -> None:
    """While the box is lifted and turned (up to 0.1 m/s), each tick's pad-in-object pose and
    slip equal those MuJoCo's kinematics give for that tick's logged state (1e-9), not the
    pad before a step against the object after it (0.1 mm apart at that speed)."""
    result = coop_qp.run("two_panda_pads", duration=1.5)
    log = result.log
    ex = log.extra
    scene = make_scene(result.assembly)
    speed = np.linalg.norm(np.diff(log.object_pose[:, :3, 3], axis=0), axis=1) / np.diff(log.t)
    assert np.max(speed) > 0.05  # the box moves: a one-step offset would show
    for k in np.linspace(0, log.ticks - 1, 25).astype(int):
        for i in range(2):
            scene.set_arm_state(i, log.q[i][k])
        pose = log.object_pose[k]
        scene.set_object_pose(pin.SE3(pose[:3, :3], pose[:3, 3]))
        for i in range(2):
            here = _pad_in_object(scene, i)
            np.testing.assert_allclose(ex["contact_pad_in_object"][k, i], here, atol=1e-9)
            ref = ex["contact_slip_reference"][k, i]
            move = np.linalg.solve(ref, here)
            assert ex["contact_slip_m"][k, i] == pytest.approx(
                np.linalg.norm(move[:3, 3]), abs=1e-9
            )
            assert ex["contact_slip_rad"][k, i] == pytest.approx(
                np.linalg.norm(pin.log3(move[:3, :3])), abs=1e-9
            )
    assert result.metrics.extra["slip_max_m"] < 1e-4


@pytest.mark.slow
def test_a_creeping_pad_ends_grasp_lost() -> None:
    """Three arms on pads under pinv (no cones): the Panda's pad turns on the box with corners
    on MuJoCo's friction limit; the run ends grasp_lost (which pad, when, how fast) long before
    the 5 mm / 0.05 rad slip thresholds, and the true margin reaches 0."""
    m = coop_qp.run(DATA / "three_arm_pads_pinv.toml").metrics
    assert m.status == "grasp_lost"
    assert m.status_detail.startswith("grasp_lost at t = ")
    assert "pad 0 (panda) slides on the object at" in m.status_detail
    assert "mrad/s" in m.status_detail
    assert m.extra["slip_max_rad"] < 0.005 and m.extra["slip_max_m"] < 0.001
    assert m.extra["friction_margin_true_min"] == pytest.approx(0.0, abs=1e-6)


def _monitor(ticks: int) -> ContactMonitor:
    assembly = assemble(load_scenario("two_panda_pads"))
    scene = make_scene(assembly)
    for i, q in enumerate(assembly.q0):
        scene.set_arm_state(i, q)
    scene.forward()
    return ContactMonitor(scene, ticks, SlidingCheck(window=0.1))


def test_a_pad_at_rest_on_its_limit_is_not_sliding() -> None:
    """On the limit for the whole window but not moving: no slide; turning 0.2 mrad/s on the
    limit: sliding at that rate; on the limit for less than the window: no slide yet."""
    mon = _monitor(400)
    w = mon.window
    assert w == 100
    k = 300
    mon.pad_in_object[:, 0] = np.eye(4)
    mon.at_limit[:, 0] = True
    mon.limit_run[0] = k + 1
    assert mon.slide_rate(k, 0) is None
    for j in range(400):  # turning about z at 2e-4 rad/s
        mon.pad_in_object[j, 0, :3, :3] = pin.exp3(np.array([0.0, 0.0, 2e-4 * j * 1e-3]))
    rate = mon.slide_rate(k, 0)
    assert rate is not None
    assert rate[0] == pytest.approx(0.0, abs=1e-12)
    assert rate[1] == pytest.approx(2e-4, rel=1e-9)
    mon.limit_run[0] = w  # on the limit for less than the window
    assert mon.slide_rate(k, 0) is None
