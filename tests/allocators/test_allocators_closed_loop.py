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
