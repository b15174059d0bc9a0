"""The new allocators in closed loop (MuJoCo) under the augmented-object controller: on the
heavy task, where alpha exceeds a Panda wrist's limit (tests/controllers/test_qp_closed_loop.py),
the torque-aware and own-dynamics splits stay within every limit and track."""

from __future__ import annotations

import pytest

from coop_qp.api import run

pytestmark = pytest.mark.slow

NEW = ("min_torque", "pinv", "alpha_load", "qp_minimax")


@pytest.fixture(scope="module")
def heavy_metrics() -> dict:
    return {a: run("heavy_two_panda", "augmented_object", a).metrics for a in NEW}


@pytest.mark.parametrize("allocator", NEW)
def test_heavy_task_within_limits_and_tracks(heavy_metrics, allocator):
    """Status ok, no saturated tick, peak ratio < 1, position error < 0.1 mm."""
    m = heavy_metrics[allocator]
    assert m.status == "ok" and m.allocator == allocator
    assert m.saturated_ticks == 0 and m.peak_torque_ratio < 1.0
    assert m.position_error_max_m < 0.1e-3


def test_minimax_has_the_lowest_peak_on_the_heavy_task(heavy_metrics):
    """qp_minimax's measured peak torque ratio is below every other new allocator's."""
    peaks = {a: m.peak_torque_ratio for a, m in heavy_metrics.items()}
    assert min(peaks, key=peaks.__getitem__) == "qp_minimax", peaks


def test_pinv_and_alpha_load_squeeze_less_than_alpha():
    """Two Pandas, 1.5 s: internal force measured at the welds, pinv < 0.1 N and alpha_load
    below alpha's."""
    alpha = run("two_panda_box", allocator="alpha", duration=1.5).metrics
    load = run("two_panda_box", allocator="alpha_load", duration=1.5).metrics
    pinv = run("two_panda_box", allocator="pinv", duration=1.5).metrics
    assert pinv.internal_force_rms_N < 0.1
    assert load.internal_force_rms_N < alpha.internal_force_rms_N


@pytest.mark.slow
@pytest.mark.parametrize("allocator", ["qp", "qp_minimax"])
def test_qp_allocators_hold_their_internal_bounds_as_measured_on_three_mixed_arms(allocator):
    """Panda, xArm7 (dry friction) and UR5 under the QP allocators' 20 N / 5 N m bounds: the
    internal wrench measured at MuJoCo's welds stays within 1 % of them (the dry-friction
    margin), the report carries the bounds, and the status is ok."""
    from coop_qp import api

    m = api.run("three_arm_box", controller="augmented_object", allocator=allocator).metrics
    assert m.status == "ok", m.status_detail
    assert m.extra["internal_force_bound_N"] == 20.0
    assert m.extra["internal_moment_bound_Nm"] == 5.0
    assert m.internal_force_max_N <= 1.01 * 20.0
    assert m.internal_torque_max_Nm <= 1.01 * 5.0
    assert max(m.internal_force_max_N / 20.0, m.internal_torque_max_Nm / 5.0) > 0.9  # active


def test_a_qp_allocator_over_its_bounds_as_measured_is_bound_exceeded():
    """The QP allocator's report reads its bounds from the run's provenance, so a run whose
    measured internal wrench exceeds them by more than 1 % ends bound_exceeded, not ok."""
    import numpy as np

    from coop_qp.reports import qp_allocator_report
    from coop_qp.status import StatusLimits, judge

    class Log:
        extra = {
            "qp_iterations": np.ones(3),
            "qp_solve_time_us": np.ones(3),
            "qp_relaxed": np.zeros(3),
            "qp_failed": np.zeros(3),
        }
        internal_wrenches = np.zeros((3, 3, 6))
        provenance = {
            "allocator_params": {"settings": {"internal_force": 20.0, "internal_moment": 5.0}}
        }

    Log.internal_wrenches[1, 2, 0] = 21.7
    report = qp_allocator_report(Log())  # type: ignore[arg-type]
    assert report["internal_force_peak_N"] == 21.7 and report["internal_bound_exceeded_ticks"] == 1
    verdict = judge("ok", 0.0, 0.0, 0, 0.5, report, StatusLimits())
    assert verdict.status.value == "bound_exceeded"
    assert "internal force 21.700 N as measured > its bound 20 N" in verdict.detail
