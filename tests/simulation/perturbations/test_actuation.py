"""The joint torque loop measured in MuJoCo: the lag's step response, the noise, the ripple."""

from __future__ import annotations

import numpy as np
import pytest

from coop_qp.api import make_scene
from coop_qp.scenario.assembly import assemble
from coop_qp.scenario.perturbations import Perturbations
from coop_qp.scenario.task_file import load_scenario
from coop_qp.simulation.perturbations.actuation import TorqueLoop


@pytest.fixture(scope="module")
def scene():
    return make_scene(assemble(load_scenario("two_panda_box")))


def _loop(scene, **params) -> TorqueLoop:
    limits = [a.limits.torque for a in scene.arms]
    return TorqueLoop(
        Perturbations(**params),
        scene.model.opt.timestep,
        limits,
        np.random.default_rng(1),
        np.random.default_rng(2),
    )


def _applied(scene) -> np.ndarray:
    return np.concatenate([scene.data.actuator_force[ids] for ids in scene.arm_actuators])


def test_lag_step_response_has_its_time_constant(scene):
    """A step of the command through a 20 Hz torque loop reaches 1 - 1/e of its size in MuJoCo's
    actuators after 1 / (2 pi 20 Hz) = 7.96 ms."""
    loop = _loop(scene, torque_bandwidth_hz=20.0)
    sizes = [a.nv for a in scene.arms]
    q = [scene.arm_state(i)[0] for i in range(len(sizes))]
    zero = [np.zeros(n) for n in sizes]
    step = [np.full(n, 0.5) for n in sizes]
    scene.set_torques(loop.apply(zero, q))
    dt = scene.model.opt.timestep
    times, response = [], []
    for k in range(40):
        scene.set_torques(loop.apply(step, q))
        scene.forward()  # MuJoCo's actuator force of this step's control
        times.append((k + 1) * dt)  # the torque of step k is the lag's output at its end
        response.append(_applied(scene)[0] / 0.5)
    times, response = np.array(times), np.array(response)
    target = 1 - np.exp(-1)
    i = int(np.argmax(response >= target))
    t63 = np.interp(target, response[i - 1 : i + 1], times[i - 1 : i + 1])
    assert t63 == pytest.approx(1 / (2 * np.pi * 20.0), rel=0.02)
    # and the whole response is first order: -ln(1 - y) is a line through 0 of slope 1/T
    slope = np.polyfit(times, -np.log(1 - response), 1)
    assert slope[0] == pytest.approx(2 * np.pi * 20.0, rel=1e-6)
    assert abs(slope[1]) < 1e-6


def test_noise_has_the_configured_std(scene):
    """Torque noise of 1 % of the limits: MuJoCo applies the command plus noise whose std is
    1 % of each joint's limit."""
    loop = _loop(scene, torque_noise=0.01)
    sizes = [a.nv for a in scene.arms]
    limits = np.concatenate([a.limits.torque for a in scene.arms])
    q = [scene.arm_state(i)[0] for i in range(len(sizes))]
    cmd = [np.full(n, 0.2) for n in sizes]
    rows = []
    for _ in range(400):
        scene.set_torques(loop.apply(cmd, q))
        scene.forward()
        rows.append((_applied(scene) - 0.2) / limits)
    x = np.array(rows)
    assert float(np.std(x)) == pytest.approx(0.01, rel=0.05)
    assert abs(float(np.mean(x))) < 5 * 0.01 / np.sqrt(x.size)


def test_ripple_period_and_amplitude(scene):
    """The ripple repeats every 2 pi / n rad of its joint and peaks at r tau_max."""
    loop = _loop(scene, torque_ripple=0.01, torque_ripple_cycles=200.0)
    limits = loop.limit
    n = limits.size
    period = 2 * np.pi / 200.0
    q0 = np.linspace(-1.0, 1.0, n)
    sweep = np.array([loop.ripple_torque(q0 + s) for s in np.linspace(0, period, 721)])
    np.testing.assert_allclose(sweep.max(axis=0), 0.01 * limits, rtol=1e-4)
    np.testing.assert_allclose(sweep.min(axis=0), -0.01 * limits, rtol=1e-4)
    np.testing.assert_allclose(sweep[0], sweep[-1], atol=1e-12)
    assert np.ptp(loop.phase) > 0.5  # drawn phases differ between joints
