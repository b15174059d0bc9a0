"""The QP controllers in MuJoCo, closed loop (slow: about a minute in all).

The targets of the QP issue: on the heavy task alpha exceeds a joint limit during the
move while the QP controller (and the QP allocator) keep every commanded torque within
its limit and still track, with the internal wrench measured at the welds inside its
bounds; on the default task the QP tracks at least as well as the augmented-object
controller; the QP runs for N arms and for non-redundant arms.
"""

from __future__ import annotations

import numpy as np
import pytest

import coop_qp.api as api
from coop_qp.api import make_scene
from coop_qp.controllers.qp import QPController
from coop_qp.metrics import compute_metrics
from coop_qp.qp.cooperative.formulation import decode
from coop_qp.qp.cooperative.model import TickModel
from coop_qp.qp.solver import Backend, make_solver
from coop_qp.reports import controller_report
from coop_qp.scenario.assembly import assemble
from coop_qp.scenario.task_file import load_scenario
from coop_qp.simulation.runner import LoopSettings, run_closed_loop

pytestmark = pytest.mark.slow

QP_KEYS = (
    "qp_iterations_median",
    "qp_solve_time_median_us",
    "qp_relaxed_ticks",
    "qp_failed_ticks",
)


@pytest.fixture(scope="module")
def heavy_qp():
    """The heavy task with its QP controller, every tick's QP and model recorded."""
    asm = assemble(load_scenario("heavy_two_panda"))
    ctrl = asm.controller
    assert isinstance(ctrl, QPController)
    ctrl.fast = None  # the readable reference path: its tick models are recorded
    ctrl.recorder = []
    ticks: list[TickModel] = []
    original = ctrl.tick

    def tick(t, state):  # noqa: ANN001, ANN202
        model = original(t, state)
        ticks.append(model)
        return model

    ctrl.tick = tick  # type: ignore[method-assign]
    log = run_closed_loop(make_scene(asm), ctrl, asm.q0, LoopSettings(asm.scenario.duration))
    return ctrl, ticks, compute_metrics(log, controller_report(log, ctrl.params))


def test_heavy_task_alpha_exceeds_the_limits():
    """With alpha, the augmented-object controller commands more than a joint's limit
    during the move (not at rest): status saturated."""
    r = api.run("heavy_two_panda", controller="augmented_object")
    m = r.metrics
    assert m.status == "saturated" and m.allocator == "alpha"  # commanded beyond the limits
    assert m.peak_torque_ratio > 1.2 and m.saturated_ticks > 100
    tau_ratio = np.max(
        [np.max(np.abs(t) / a.torque_limit, axis=1) for t, a in zip(r.log.tau, r.log.arms)], axis=0
    )
    assert np.max(tau_ratio[r.log.t < 0.3]) < 1.0  # within limits at rest


def test_heavy_task_qp_within_limits_and_tracks(heavy_qp):
    """The QP controller: peak ratio <= 1, no saturated tick, < 0.1 mm and 1e-3 rad of
    error, no relaxed or failed QP, internal wrench at the welds within its bounds."""
    _, _, m = heavy_qp
    assert m.status == "ok"
    assert m.peak_torque_ratio <= 1.0 and m.saturated_ticks == 0
    assert m.position_error_max_m < 1e-4 and m.orientation_error_max_rad < 1e-3
    ex = m.extra
    assert all(k in ex for k in QP_KEYS) and all(k in m.to_dict() for k in QP_KEYS)
    assert ex["qp_relaxed_ticks"] == 0 and ex["qp_failed_ticks"] == 0
    assert ex["internal_force_peak_N"] <= ex["internal_force_bound_N"]
    assert ex["internal_moment_peak_Nm"] <= ex["internal_moment_bound_Nm"]
    assert ex["internal_bound_exceeded_ticks"] == 0


def test_proxqp_matches_references_on_qps_of_this_run(heavy_qp):
    """On every 10th QP recorded in this run, ProxQP's torques equal quadprog's and daqp's
    to 1e-6 relative."""
    ctrl, ticks, _ = heavy_qp
    prox = make_solver(Backend.PROXQP)
    refs = [make_solver(Backend.QUADPROG), make_solver(Backend.DAQP)]
    for k in range(0, len(ticks), 10):
        p, tk = ctrl.recorder[k], ticks[k]
        s = prox.solve(p)
        assert s.found
        tau = np.concatenate(decode(ctrl.layout, tk, s.x).torques)
        for ref in refs:
            r = ref.solve(p)
            assert r.found
            tau_ref = np.concatenate(decode(ctrl.layout, tk, r.x).torques)
            assert np.max(np.abs(tau - tau_ref)) <= 1e-6 * np.max(np.abs(tau_ref))


def test_heavy_task_qp_allocator_within_limits():
    """The augmented-object controller with the QP allocator stays within the limits."""
    r = api.run("heavy_two_panda", controller="augmented_object", allocator="qp")
    m = r.metrics
    assert m.status == "ok" and m.allocator == "qp"
    assert m.peak_torque_ratio <= 1.0 and m.saturated_ticks == 0
    assert m.position_error_max_m < 1e-4
    assert m.extra["qp_allocator_calls"] == m.ticks and m.extra["qp_failed_ticks"] == 0


def test_heavy_task_minimax():
    """The minimax QP: within the limits, tracking, and a peak well below the weighted QP's
    0.94 on the same task (0.78)."""
    m = api.run("heavy_two_panda", controller="qp_minimax").metrics
    assert m.status == "ok" and m.saturated_ticks == 0
    assert m.peak_torque_ratio < 0.85
    assert m.position_error_max_m < 1e-4
    assert m.extra["qp_failed_ticks"] == 0 and m.extra["qp_relaxed_ticks"] == 0


def test_default_task_tracks_at_least_as_well_as_augmented_object():
    """On two_panda_box (``--controller qp`` with its own defaults), the QP's largest
    position and orientation errors are no larger than the augmented-object controller's."""
    qp = api.run("two_panda_box", controller="qp").metrics
    ao = api.run("two_panda_box").metrics
    assert qp.status == ao.status == "ok"
    assert qp.position_error_max_m <= ao.position_error_max_m
    assert qp.orientation_error_max_rad <= ao.orientation_error_max_rad
    assert qp.saturated_ticks == 0 and qp.extra["qp_failed_ticks"] == 0


@pytest.mark.parametrize(("task", "max_error"), [("two_ur5_box", 1e-4), ("three_arm_box", 5e-4)])
def test_non_redundant_and_three_arm_tasks(task, max_error):
    """The QP runs the UR5 (six joints, no null space) and the three-arm team."""
    m = api.run(task, controller="qp").metrics
    assert m.status == "ok"
    assert m.position_error_max_m < max_error
    assert m.peak_torque_ratio <= 1.0 and m.saturated_ticks == 0
    assert m.extra["qp_failed_ticks"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["qp", "qp_minimax"])
def test_internal_bounds_hold_as_measured_on_three_mixed_arms(controller: str) -> None:
    """Two Pandas and an xArm7 with its dry friction under 20 N / 5 N m bounds: the peaks of
    the internal wrench measured at MuJoCo's welds stay within 1 % of the bounds (the default
    margin of a team with dry friction), and the status is ok, not bound_exceeded."""
    from pathlib import Path

    task = Path(__file__).parents[1] / "data" / "panda_panda_xarm_qp.toml"
    m = api.run(task, controller=controller).metrics
    assert m.status == "ok", m.status_detail
    assert m.internal_force_max_N <= 1.01 * 20.0
    assert m.internal_torque_max_Nm <= 1.01 * 5.0
    assert m.extra["internal_force_peak_N"] == m.internal_force_max_N
    assert m.internal_force_max_N > 17.0  # the bound is active: the test can fail
