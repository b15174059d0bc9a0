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
