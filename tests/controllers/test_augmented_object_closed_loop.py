"""Closed-loop runs in MuJoCo: the controller is judged by what the simulator does."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from coop_qp.api import make_scene, run
from coop_qp.controllers.controller import Controller, ControlOutput
from coop_qp.models.trajectory import Hold
from coop_qp.scenario.assembly import assemble
from coop_qp.scenario.task_file import load_scenario
from coop_qp.simulation.runner import LoopSettings, run_closed_loop

DATA = Path(__file__).parents[1] / "data"

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("allocator", ["alpha", "equal"])
def test_default_task_tracks(allocator):
    """Two Pandas, exact beliefs: position error <= 0.5 mm, orientation <= 0.005 rad, no
    saturation, status ok (issue targets), for alpha and the equal split."""
    m = run("two_panda_box", allocator=allocator).metrics
    assert m.status == "ok"
    assert m.position_error_max_m <= 0.5e-3
    assert m.orientation_error_max_rad <= 0.005
    assert m.saturated_ticks == 0 and m.peak_torque_ratio < 1.0
    assert m.ticks == 3000


@pytest.mark.parametrize("task", ["two_ur5_box", "three_arm_box"])
def test_ur5_and_three_arm_tasks_track(task):
    """Non-redundant arms and three arms of three makers: <= 2 mm and <= 0.01 rad."""
    m = run(task).metrics
    assert m.status == "ok"
    assert m.position_error_max_m <= 2e-3
    assert m.orientation_error_max_rad <= 0.01
    assert m.saturated_ticks == 0


def test_non_squeezing_allocator_commands_no_squeeze():
    """With an exact model the non-squeezing allocator leaves < 0.05 N of internal force in
    the welds, measured in MuJoCo; alpha leaves more."""
    ns = run("two_panda_box", allocator="non_squeezing", duration=1.5).metrics
    alpha = run("two_panda_box", allocator="alpha", duration=1.5).metrics
    assert ns.internal_force_rms_N < 0.05
    assert alpha.internal_force_rms_N > 10 * ns.internal_force_rms_N


def test_singular_configuration_ends_the_run_with_a_status(tmp_path: Path):
    """UR5s whose wrists pass through their singularity during the turn: the run stops with
    a status (the singular arm, or the divergence when a joint hits its stiff limit first),
    never with NaN torques."""
    text = Path(load_scenario("two_ur5_box").path).read_text()
    text = text.replace(
        "xyz = [0.45, -0.6, 0.0], rpy = [0.0, 0.0, 1.5708]",
        "xyz = [0.0, -0.5, 0.0], rpy = [0.0, 0.0, 0.0]",
    )
    text = text.replace(
        "xyz = [0.45, 0.6, 0.0], rpy = [0.0, 0.0, -1.5708]",
        "xyz = [0.0, 0.5, 0.0], rpy = [0.0, 0.0, 0.0]",
    )
    path = tmp_path / "singular.toml"
    path.write_text(text)
    result = run(path)
    m = result.metrics
    # Since the MuJoCo joint limits are stiff, the left UR5 reaches a limit at 2.4 s, before
    # the singularity (with MuJoCo's soft limits it went past it and failed singular at 2.1 s).
    assert (
        m.status == "controller_failed"
        and m.status_detail.startswith("controller failed at t = ")
        and "is singular (condition number" in m.status_detail
    ) or (m.status == "diverged" and m.joint_limit_ticks > 0)
    assert all(np.all(np.isfinite(t)) for t in result.log.tau)
    assert 0 < result.log.ticks < 3000


class _Shove(Controller):
    """Commands a huge constant torque on every joint."""

    name = "shove"

    def __init__(self, nv: list[int], pose) -> None:
        self.nv, self.ref = nv, Hold(pose)

    def compute(self, t: float, state) -> ControlOutput:
        return ControlOutput(tuple(np.full(n, 5e3) for n in self.nv), self.ref(t))


def test_diverging_simulation_reports_diverged(tmp_path: Path, monkeypatch):
    """Arms with (absurd) 1e5 N m limits pushed at 5e3 N m run away: status 'diverged at t =
    ...' with the time, the log up to then, no exception."""
    folder = tmp_path / "robots"
    folder.mkdir()
    base = Path(__file__).parents[2] / "robots" / "panda.toml"
    (folder / "panda_strong.toml").write_text(
        base.read_text().replace('name = "panda"', 'name = "panda_strong"')
        + "\n[limits]\ntorque = [1e5, 1e5, 1e5, 1e5, 1e5, 1e5, 1e5]\n"
    )
    monkeypatch.setenv("COOP_QP_ROBOT_PATH", str(folder))
    text = (
        Path(load_scenario("two_panda_box").path)
        .read_text()
        .replace('model = "panda"', 'model = "panda_strong"')
    )
    path = tmp_path / "strong.toml"
    path.write_text(text)
    task = assemble(load_scenario(path))
    scene = make_scene(task)
    log = run_closed_loop(
        scene, _Shove(task.team.dofs, task.scenario.object_pose.se3()), task.q0, LoopSettings(2.0)
    )
    assert log.status.startswith("diverged at t = ")
    assert 0 < log.ticks < 2000
    assert np.all(np.isfinite(log.object_pose))


def test_object_integral_clamps_and_resets_on_saturation():
    """The integral adds K_I int e dt, clamped to integral_max per axis (anti-windup), resets
    to zero on a saturated tick, and stays off on an axis with K_I = 0."""
    from coop_qp.controllers.augmented_object import ObjectIntegral

    ki = np.array([1000.0, 1000.0, 0.0, 500.0, 500.0, 500.0])
    z = ObjectIntegral(ki, np.full(6, 2.0))
    e = np.array([1e-3, -1e-3, 1.0, 1e-3, 0.0, 0.0])
    z.update(0.0, e, saturated=False)  # the first tick has no dt
    np.testing.assert_array_equal(z.bias(), 0.0)
    z.update(0.001, e, saturated=False)
    np.testing.assert_allclose(z.bias(), ki * e * 0.001, atol=1e-15)
    for k in range(2, 5000):
        z.update(0.001 * k, e, saturated=False)
    np.testing.assert_allclose(z.bias(), [2.0, -2.0, 0.0, 2.0, 0.0, 0.0], atol=1e-12)
    z.update(5.0, e, saturated=True)
    np.testing.assert_array_equal(z.bias(), 0.0)


def _final_errors(task, **params):
    import dataclasses

    from coop_qp.metrics import tracking_errors

    sc = load_scenario(task)
    p = dataclasses.replace(sc.controller.params, **params)
    sc = dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, params=p))
    result = run(sc, duration=3.2)
    pos, rot = tracking_errors(result.log)
    return result, float(pos[-1]), float(rot[-1])


@pytest.mark.slow
def test_integral_removes_the_steady_error_of_dry_friction():
    """A Panda and two xArm7s (1 N m dry friction per joint): without the integral the
    object stops 0.34 mm / 1.2 mrad off its goal (stiction); with the default integral it
    ends within 0.2 mm / 1 mrad of it, on the compiled path."""
    task = DATA / "two_xarm_panda_heavy.toml"
    _, pos_off, rot_off = _final_errors(task, ki=0.0, ki_rot=0.0)
    assert pos_off > 3e-4 and rot_off > 1.1e-3
    result, pos, rot = _final_errors(task)
    assert result.metrics.status == "ok"
    assert result.assembly.controller.fast_path_refusal is None
    assert pos <= 2e-4 and rot <= 1e-3
