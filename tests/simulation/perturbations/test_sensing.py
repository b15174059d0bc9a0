"""Joint encoders, velocity estimates and wrist sensors, measured in the closed loop: what the
controller read against what MuJoCo did."""

from __future__ import annotations

import numpy as np
import pytest
from perturbed_runs import run_recorded

pytestmark = pytest.mark.slow


def _std_close(x: np.ndarray, std: float, rel: float = 0.08) -> None:
    n = x.size
    assert abs(float(np.mean(x))) < 5 * std / np.sqrt(n)
    assert float(np.std(x)) == pytest.approx(std, rel=rel)


def test_position_and_velocity_noise_have_the_configured_std():
    """The measured joint positions and velocities differ from MuJoCo's by zero-mean noise
    of the configured std."""
    run = run_recorded(joint_position_noise=2e-4, joint_velocity_noise=3e-3)
    seen_q, seen_qd = np.array(run.seen.q), np.array(run.seen.qd)
    _std_close(seen_q - run.q, 2e-4)
    _std_close(seen_qd - run.qd, 3e-3)


def test_encoder_quantizes_positions():
    """With an encoder resolution r the measured positions are multiples of r within r/2
    of the true ones."""
    r = 1e-3
    run = run_recorded(duration=0.1, encoder_resolution=r)
    seen = np.array(run.seen.q)
    np.testing.assert_allclose(seen / r, np.round(seen / r), atol=1e-9)
    assert np.max(np.abs(seen - run.q)) <= r / 2 + 1e-12
    assert np.max(np.abs(seen - run.q)) > r / 4  # the quantization is visible


def test_velocity_from_difference():
    """velocity_from = "difference": the raw velocity is the difference of MuJoCo's
    positions over a step; a 100 Hz filter on quantized positions tracks the true velocity
    better than the raw difference does."""
    run = run_recorded(duration=0.2, velocity_from="difference")
    dt = 1e-3
    seen = np.array(run.seen.qd)
    np.testing.assert_allclose(seen[1:], np.diff(run.q, axis=0) / dt, atol=1e-9)
    np.testing.assert_array_equal(seen[0], 0.0)

    raw = run_recorded(duration=0.6, velocity_from="difference", encoder_resolution=2e-5)
    filt = run_recorded(
        duration=0.6, velocity_from="difference", encoder_resolution=2e-5, velocity_filter_hz=100.0
    )
    err_raw = np.sqrt(np.mean((np.array(raw.seen.qd)[1:] - raw.qd[1:]) ** 2))
    err_filt = np.sqrt(np.mean((np.array(filt.seen.qd)[1:] - filt.qd[1:]) ** 2))
    assert err_filt < 0.5 * err_raw, (err_filt, err_raw)


def test_wrench_noise_has_the_configured_std():
    """The wrist readings differ from MuJoCo's weld wrenches of the step before by noise of
    the configured force and torque std."""
    run = run_recorded(wrench_force_noise=0.5, wrench_torque_noise=0.02)
    seen = np.array(run.seen.wrenches)[1:]
    true = run.log.grasp_wrenches[:-1]
    _std_close(seen[..., :3] - true[..., :3], 0.5)
    _std_close(seen[..., 3:] - true[..., 3:], 0.02)
