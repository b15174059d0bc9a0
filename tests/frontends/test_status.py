"""A run's status follows what happened: saturated, tracking lost, controller failed."""

from __future__ import annotations

import pytest

import coop_qp
from coop_qp.exceptions import ScenarioError
from coop_qp.scenario.task_file import parse_scenario
from coop_qp.status import RunStatus, StatusLimits, judge
from coop_qp.studies.sweep import load_task_data


def test_judge_orders_the_criteria_and_lists_them_all():
    """Saturated and tracking lost at once: the status is saturated (the cause), both listed;
    a failed QP tick is a controller failure; a divergence wins over everything."""
    limits = StatusLimits()
    v = judge("ok", 0.02, 0.0, 5, 1.4, {}, limits)
    assert v.status is RunStatus.SATURATED
    assert v.violations == (RunStatus.SATURATED, RunStatus.TRACKING_LOST)
    assert v.detail == (
        "5 ticks beyond 1 x the torque limit (peak 1.400); position error 20.0 mm > 10 mm"
    )
    assert judge("ok", 0.0, 0.0, 0, 0.5, {"qp_failed_ticks": 3}, limits).detail == (
        "3 failed QP ticks"
    )
    v = judge("diverged at t = 0.1 s: non-finite state", 1.0, 1.0, 9, 9.0, {}, limits)
    assert v.violations == (RunStatus.DIVERGED, RunStatus.SATURATED, RunStatus.TRACKING_LOST)
    assert judge("ok", 0.009, 0.049, 0, 0.99, {}, limits).status is RunStatus.OK


def test_internal_bound_exceeded_as_measured_is_a_status():
    """A measured internal peak more than 1 % over its configured bound is bound_exceeded
    (after saturated, before tracking_lost); within 1 % it is ok; no bound, no check."""
    limits = StatusLimits()
    report = {
        "internal_force_bound_N": 20.0,
        "internal_force_peak_N": 20.5,
        "internal_moment_bound_Nm": 5.0,
        "internal_moment_peak_Nm": 5.04,
        "internal_bound_exceeded_ticks": 229,
    }
    v = judge("ok", 0.0, 0.0, 0, 0.5, report, limits)
    assert v.status is RunStatus.BOUND_EXCEEDED
    assert v.detail == (
        "internal force 20.500 N as measured > its bound 20 N (+1%), 229 ticks over"
    )
    v = judge("ok", 0.02, 0.0, 3, 1.2, report, limits)
    assert v.violations == (
        RunStatus.SATURATED,
        RunStatus.BOUND_EXCEEDED,
        RunStatus.TRACKING_LOST,
    )
    within = {**report, "internal_force_peak_N": 20.19}
    assert judge("ok", 0.0, 0.0, 0, 0.5, within, limits).status is RunStatus.OK
    loose = limits.replace(internal_bound_tolerance=0.05)
    assert judge("ok", 0.0, 0.0, 0, 0.5, report, loose).status is RunStatus.OK
    assert judge("ok", 0.0, 0.0, 0, 0.5, {"internal_force_peak_N": 99.0}, limits).status is (
        RunStatus.OK
    )


def test_limits_table_is_parsed_and_checked():
    """[limits] in a task sets the thresholds; a negative one names the field."""
    path, data = load_task_data("two_panda_box")
    sc = parse_scenario({**data, "limits": {"position_error_max": 0.002}}, path)
    assert sc.limits.position_error_max == 0.002 and sc.limits.torque_ratio_max == 1.0
    with pytest.raises(ScenarioError, match=r"field 'limits.torque_ratio_max': must be positive"):
        parse_scenario({**data, "limits": {"torque_ratio_max": -1.0}}, path)
    with pytest.raises(ScenarioError, match="field 'limits.position_eror_max': unknown field"):
        parse_scenario({**data, "limits": {"position_eror_max": 1.0}}, path)


def test_a_tight_tracking_limit_gives_tracking_lost():
    """0.3 s of the default task tracks to microns; a 1 nm threshold calls it tracking_lost."""
    ok = coop_qp.run("two_panda_box", duration=0.3).metrics
    assert ok.status == "ok" and ok.status_detail == ""
    lost = coop_qp.run(
        "two_panda_box", duration=0.3, limits=StatusLimits(position_error_max=1e-9)
    ).metrics
    assert lost.status == "tracking_lost"
    assert lost.status_detail.startswith("position error ")
    assert lost.status_detail.endswith(" mm > 1e-06 mm")


@pytest.mark.slow
def test_heavy_box_saturates_under_alpha_and_not_under_the_qp():
    """7 kg on two Pandas: the augmented object with alpha commands beyond the wrist limits
    (status saturated), the torque-limited QP controller does not (ok)."""
    alpha = coop_qp.run("heavy_two_panda", controller="augmented_object").metrics
    assert alpha.status == "saturated" and alpha.saturated_ticks > 100
    assert alpha.peak_torque_ratio > 1.2
    qp = coop_qp.run("heavy_two_panda").metrics
    assert qp.status == "ok" and qp.peak_torque_ratio <= 1.0
