"""Control period, latency and jitter, measured in MuJoCo: the torque its actuators applied
against what the controller commanded."""

from __future__ import annotations

import numpy as np
import pytest
from perturbed_runs import run_recorded

from coop_qp.simulation.perturbations.loop import APPLIED_TORQUE

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("k", [1, 4])
def test_latency_shifts_the_applied_torque(k):
    """With a latency of k steps, MuJoCo applies at step n the torque commanded at n - k (the
    first command before it arrives)."""
    run = run_recorded(duration=0.7, latency_ticks=k)
    applied = run.log.extra[APPLIED_TORQUE]
    np.testing.assert_allclose(applied[k:], run.tau[:-k], rtol=0, atol=1e-12)
    np.testing.assert_allclose(applied[:k], np.repeat(run.tau[:1], k, axis=0), atol=1e-12)
    assert np.max(np.abs(np.diff(run.tau, axis=0))) > 1e-3  # the motion starts at 0.5 s


def test_control_period_holds_the_command():
    """With a control period of 4 steps the controller runs every 4th step and the command is
    held in between; the logged reference is the trajectory's at each step."""
    run = run_recorded(duration=0.7, control_period_ticks=4)
    T = run.log.ticks
    assert len(run.seen.t) == (T + 3) // 4
    np.testing.assert_allclose(run.seen.t, run.log.t[::4])
    held = run.tau[(np.arange(T) // 4) * 4]
    np.testing.assert_array_equal(run.tau, held)
    np.testing.assert_allclose(run.log.extra[APPLIED_TORQUE], run.tau, atol=1e-12)
    ref = run.world.reference
    assert ref is not None
    for n in (1, 2, 3, 101):
        np.testing.assert_allclose(run.log.desired_pose[n], ref(run.log.t[n]).pose.homogeneous)


def test_jitter_delays_within_bounds():
    """With latency 1 and jitter 2 every applied torque is a command of 1 to 3 steps before,
    and every delay from 1 to 3 occurs."""
    run = run_recorded(duration=0.7, latency_ticks=1, jitter_ticks=2)
    applied = run.log.extra[APPLIED_TORQUE]
    for n in range(3, run.log.ticks):
        lags = [d for d in (1, 2, 3) if np.allclose(applied[n], run.tau[n - d], atol=1e-12)]
        assert lags, n
    # while the object moves (after 0.5 s) consecutive commands differ: the match is a delay
    moving = np.abs(np.diff(run.tau[500:], axis=0)).max(axis=1) > 1e-9
    assert np.all(moving)
    assert sorted(set(run.world.channel.delays)) == [1, 2, 3]
