"""Trajectories: twists and accelerations are the derivatives of the poses (checked by
finite differences)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from coop_qp.models.trajectory import Hold, MinimumJerk, SumOfSines, min_jerk_profile
from coop_qp.spatial import se3

START = se3([0.4, 0.1, 0.3], [0.2, -0.1, 0.5])


def _fd_twist(traj, t, h=1e-6):
    a, b = traj(t - h), traj(t + h)
    v = (b.pose.translation - a.pose.translation) / (2 * h)
    w = pin.log3(b.pose.rotation @ a.pose.rotation.T) / (2 * h)
    return np.r_[v, w]


TRAJECTORIES = {
    "min_jerk": MinimumJerk(START, [0.2, -0.1, 0.05], [0.1, 0.2, 0.35], start=0.5, duration=2.0),
    "sines": SumOfSines(
        START,
        amplitudes=np.array(
            [[0.05, 0.02], [0.03, 0.0], [0.02, 0.01], [0.2, 0.0], [0.1, 0.05], [0.3, 0.1]]
        ),
        frequencies=np.array([[0.3, 0.7]] * 6),
        ramp=1.0,
    ),
}


@pytest.mark.parametrize("name", TRAJECTORIES)
def test_twist_and_acceleration_are_derivatives(name):
    """The twist is d/dt of the pose and the acceleration d/dt of the twist (world axes)."""
    traj = TRAJECTORIES[name]
    for t in np.linspace(0.1, 2.9, 15):
        np.testing.assert_allclose(traj(t).twist, _fd_twist(traj, t), atol=1e-6)
        h = 1e-5
        fd_acc = (traj(t + h).twist - traj(t - h).twist) / (2 * h)
        np.testing.assert_allclose(traj(t).acceleration, fd_acc, atol=1e-5)


def test_min_jerk_reaches_the_displacement_and_rests():
    """The move starts and ends at rest at the start pose and at the displaced pose."""
    traj = TRAJECTORIES["min_jerk"]
    assert np.allclose(traj(0.0).pose.homogeneous, START.homogeneous)
    end = traj(2.5)
    np.testing.assert_allclose(end.pose.translation, START.translation + [0.2, -0.1, 0.05])
    np.testing.assert_allclose(
        end.pose.rotation, pin.exp3(np.array([0.1, 0.2, 0.35])) @ START.rotation
    )
    for t in (0.0, 0.5, 2.5, 3.0):
        assert np.allclose(traj(t).twist, 0) and np.allclose(traj(t).acceleration, 0)
    assert min_jerk_profile(0.5) == (0.5, 1.875, 0.0)


def test_sines_start_at_rest_and_hold_is_still():
    """The faded-in sines start at rest; a hold never moves."""
    ref = TRAJECTORIES["sines"](0.0)
    assert np.allclose(ref.twist, 0) and np.allclose(ref.acceleration, 0)
    h = Hold(START)(3.0)
    assert np.allclose(h.twist, 0) and np.allclose(h.pose.homogeneous, START.homogeneous)


def test_sines_one_pass_is_bit_identical_to_per_time_coordinates() -> None:
    """``SumOfSines`` evaluates t, t + h, t - h in one pass (vectorised numpy, or compiled):
    the reference equals, bit for bit, the one built from ``_coords`` and ``_omega`` time by
    time."""
    traj = SumOfSines(
        pin.SE3(pin.rpy.rpyToMatrix(0.1, -0.2, 0.3), np.array([0.4, 0.0, 0.3])),
        np.array([[0.05, 0.01], [0.04, 0.0], [0.03, 0.02], [0.1, 0.0], [0.0, 0.05], [0.2, 0.1]]),
        np.array([[0.37, 1.1], [0.53, 0.2], [0.71, 0.9], [0.29, 0.4], [0.41, 0.6], [0.6, 1.3]]),
        ramp=1.0,
    )
    h = 1e-6
    for t in np.linspace(-0.1, 2.5, 131):
        ref = traj(t)
        s, ds, dds = traj._coords(t)
        omega_dot = (traj._omega(t + h) - traj._omega(t - h)) / (2 * h)
        R = pin.exp3(s[3:]) @ traj.start_pose.rotation
        assert np.array_equal(ref.pose.rotation, R)
        assert np.array_equal(ref.pose.translation, traj.start_pose.translation + s[:3])
        assert np.array_equal(ref.twist, np.concatenate([ds[:3], traj._omega(t)]))
        assert np.array_equal(ref.acceleration, np.concatenate([dds[:3], omega_dot]))


@pytest.mark.parametrize("sines", [1, 2, 3, 5])
@pytest.mark.parametrize("ramp", [1.0, 0.0])
def test_compiled_sine_coordinates_are_bit_identical_to_numpy(monkeypatch, sines, ramp) -> None:
    """The compiled coordinates (kernels/sines.py) equal numpy's bit for bit, through the
    fade-in and after, for 1 to 5 sines per coordinate."""
    import coop_qp.models.trajectory as trajectory

    rng = np.random.default_rng(sines)
    traj = SumOfSines(START, rng.uniform(-0.1, 0.1, (6, sines)), rng.uniform(0.1, 1.5, (6, sines)),
                      ramp=ramp)  # fmt: skip
    times = [np.array([t, t + 1e-6, t - 1e-6]) for t in np.linspace(-0.1, 2.5, 131)]
    compiled = [traj._coords_at(x) for x in times]
    monkeypatch.setattr(trajectory, "JIT", False)
    for x, got in zip(times, compiled, strict=True):
        for a, b in zip(got, traj._coords_at(x), strict=True):
            assert np.array_equal(a, b)


def test_compiled_min_jerk_is_bit_identical_to_python() -> None:
    """The compiled profile (the sines kernel's) equals Python's float arithmetic bit for
    bit: its exponents are run-time values, so libm's pow runs in both."""
    from coop_qp.kernels.sines import _min_jerk

    for s in np.random.default_rng(0).uniform(-0.2, 1.2, 20000):
        assert _min_jerk(float(s), 2.0, 3.0) == min_jerk_profile(float(s))
