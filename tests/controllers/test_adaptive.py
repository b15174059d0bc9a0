"""The adaptive controller: Slotine-Li reference, internal-force law, stability, shipped tasks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from coop_qp.api import make_scene, run
from coop_qp.arms.operational import effector_terms
from coop_qp.controllers.adaptive import (
    AdaptiveController,
    AdaptiveParams,
    DesiredSqueeze,
    sliding_reference,
)
from coop_qp.exceptions import ScenarioError
from coop_qp.models.closed_chain import closed_chain_terms
from coop_qp.models.grasp import InternalSplit, paper_projector, squeeze_wrench
from coop_qp.models.team import TeamState
from coop_qp.models.trajectory import Hold, SumOfSines
from coop_qp.params import from_table
from coop_qp.scenario.assembly import Assembly, assemble
from coop_qp.scenario.task_file import Scenario, load_scenario

TASKS = ["adaptive_two_panda", "adaptive_two_ur5"]


def _sines(seed: int) -> SumOfSines:
    rng = np.random.default_rng(seed)
    start = pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3))
    return SumOfSines(
        start, rng.uniform(0.05, 0.3, (6, 2)), rng.uniform(0.2, 1.0, (6, 2)), ramp=0.0
    )


def test_reference_acceleration_is_the_derivative_of_the_reference_twist() -> None:
    """a_r = d/dt nu_r along a measured motion (central differences)."""
    actual, desired = _sines(1), _sines(2)
    lam = np.array([8.0, 8.0, 8.0, 5.0, 5.0, 5.0])

    def nu_r(t: float) -> np.ndarray:
        x, d = actual(t), desired(t)
        return sliding_reference(x.pose, x.twist, d.pose, d.twist, d.acceleration, lam).nu_r

    for t in (0.3, 1.1, 2.7):
        x, d = actual(t), desired(t)
        sr = sliding_reference(x.pose, x.twist, d.pose, d.twist, d.acceleration, lam)
        h = 1e-5
        np.testing.assert_allclose(sr.a_r, (nu_r(t + h) - nu_r(t - h)) / (2 * h), atol=1e-5)
        np.testing.assert_allclose(sr.s, x.twist - sr.nu_r, atol=1e-15)


def test_zero_sliding_twist_gives_exponential_convergence() -> None:
    """With nu = nu_r the pose error obeys e' = -lambda e exactly (position and rotation)."""
    desired = _sines(3)
    lam = np.array([6.0, 6.0, 6.0, 3.0, 3.0, 3.0])
    t = 0.7
    d = desired(t)
    pose = pin.SE3(
        pin.exp3(np.array([0.3, -0.2, 0.4])) @ d.pose.rotation, d.pose.translation + 0.05
    )
    nu = sliding_reference(pose, np.zeros(6), d.pose, d.twist, d.acceleration, lam).nu_r

    def error(h: float) -> np.ndarray:
        moved = pin.SE3(pin.exp3(nu[3:] * h) @ pose.rotation, pose.translation + nu[:3] * h)
        dh = desired(t + h)
        return sliding_reference(moved, nu, dh.pose, dh.twist, dh.acceleration, lam).error

    h = 1e-5
    e_dot = (error(h) - error(-h)) / (2 * h)
    np.testing.assert_allclose(e_dot, -lam * error(0.0), atol=1e-6)


def test_desired_squeeze() -> None:
    """f_d fades in linearly over the ramp, then is the constant plus its sine."""
    f = DesiredSqueeze(20.0, amplitude=5.0, frequency=0.5, ramp=1.0)
    assert f(0.0) == 0.0
    assert f(0.5) == pytest.approx(0.5 * (20.0 + 5.0 * np.sin(np.pi * 0.5)))
    assert f(2.5) == pytest.approx(20.0 + 5.0 * np.sin(2 * np.pi * 0.5 * 2.5))


def _hold_assembly(task: str, belief_is_truth: bool) -> Assembly:
    sc = load_scenario(task)
    if belief_is_truth:
        sc = dataclasses.replace(sc, belief=sc.object.inertial)
    asm = assemble(sc)
    asm.trajectory = Hold(sc.object_pose.se3())
    asm.controller.trajectory = asm.trajectory  # type: ignore[attr-defined]
    return asm


@pytest.mark.parametrize("task", TASKS)
def test_exact_belief_holds_and_squeezes_in_mujoco(task: str) -> None:
    """Belief = truth at rest: the object does not accelerate and the hands apply u_m + u_f.

    The minimum-norm split is not free of internal wrench (P u_m != 0): the welds measure
    P F_c = P u_m + f_d, which the PI loop then removes (the closed-loop tests).
    """
    asm = _hold_assembly(task, belief_is_truth=True)
    ctrl = asm.controller
    assert isinstance(ctrl, AdaptiveController)
    scene = make_scene(asm)
    for i, q in enumerate(asm.q0):
        scene.set_arm_state(i, q)
    scene.forward()
    state = TeamState(q=tuple(asm.q0), qd=tuple(np.zeros(a.nv) for a in asm.team.arms))
    ctrl.reset(state)
    t = 5.0  # past the f_d ramp
    out = ctrl.compute(t, state)
    scene.set_torques(out.torques)
    scene.forward()
    d = scene.data
    slip = float(np.max(np.abs(d.efc_R[: d.nefc] * d.efc_force[: d.nefc])))  # soft welds
    np.testing.assert_allclose(d.qacc[scene.object_dofs], 0.0, atol=3 * slip + 1e-4)
    p_1, p_2 = scene.grasp_points()
    F_c = scene.grasp_wrenches().reshape(12)
    cmd = ctrl.last
    assert cmd is not None
    np.testing.assert_allclose(F_c, cmd.motion + cmd.internal, atol=0.05)
    P = paper_projector(p_1, p_2)
    f_d = squeeze_wrench(p_1, p_2, ctrl.f_d(t))
    np.testing.assert_allclose(cmd.internal, f_d, atol=1e-9)  # feedforward only: no error yet
    np.testing.assert_allclose(P @ F_c, P @ cmd.motion + f_d, atol=0.05)


def test_lyapunov_function_decreases_in_mujoco() -> None:
    """V = 1/2 s^T H s + 1/2 theta~^T Gamma^-1 theta~ never grows in a closed loop (wrong belief)."""
    asm = _hold_assembly("adaptive_two_ur5", belief_is_truth=False)
    ctrl = asm.controller
    assert isinstance(ctrl, AdaptiveController)
    truth = asm.scenario.object.inertial
    theta_true = truth.as_vector()
    Gamma_inv = np.linalg.inv(ctrl.Gamma)
    scene = make_scene(asm)
    for i, q in enumerate(asm.q0):
        scene.set_arm_state(i, q)
    scene.forward()
    n = len(asm.team.arms)
    state = TeamState(q=tuple(asm.q0), qd=tuple(np.zeros(a.nv) for a in asm.team.arms))
    ctrl.reset(state)
    V = []
    for _ in range(300):
        q, qd = zip(*(scene.arm_state(i) for i in range(n)), strict=True)
        state = TeamState(q=q, qd=qd, grasp_wrenches=scene.grasp_wrenches())
        out = ctrl.compute(scene.time, state)
        hands = [
            effector_terms(a.terms(qi, vi)) for a, qi, vi in zip(ctrl.team.arms, q, qd, strict=True)
        ]
        pose = ctrl.team.object_state(hands[0].arm, 0).pose
        H = closed_chain_terms(hands, truth, pose).H
        s = np.asarray(out.info["sliding"])
        # theta was updated after the torques: the estimate used at this tick is the previous one.
        V.append(0.5 * s @ H @ s)
        scene.set_torques(out.torques)
        scene.step()
        e = ctrl.theta - theta_true
        V[-1] += 0.5 * e @ Gamma_inv @ e
    V = np.array(V)
    assert V[-1] < 0.5 * V[0]
    assert np.max(np.diff(V)) <= 1e-6 * V[0]  # strictly decreasing in practice


def test_parameters_are_checked() -> None:
    """Bad gains name the field and the fix; unknown keys suggest the right name."""
    with pytest.raises(ScenarioError) as bad_kf:
        from_table(AdaptiveParams, {"kf_p": 1.5}, "task.toml", "controller.")
    assert str(bad_kf.value) == (
        "task.toml: field 'controller': kf_p = 1.5 must be below 1: the wrist wrenches are one "
        "tick old, and a proportional gain of 1 or more makes the internal-force loop oscillate."
    )
    with pytest.raises(ScenarioError, match="gamma_length = 1e[+]300 m must lie between"):
        from_table(AdaptiveParams, {"gamma_length": 1e300}, "task.toml", "controller.")
    with pytest.raises(ScenarioError) as bad_split:
        from_table(AdaptiveParams, {"internal_split": "moore_penrose"}, "task.toml", "controller.")
    assert str(bad_split.value) == (
        "task.toml: field 'controller.internal_split': got 'moore_penrose'; allowed: 'paper', "
        "'non_squeezing'."
    )
    split = from_table(AdaptiveParams, {"internal_split": "non_squeezing"}, "t.toml", "c.")
    assert split.internal_split is InternalSplit.NON_SQUEEZING
    with pytest.raises(ScenarioError, match="Did you mean 'gamma'"):
        from_table(AdaptiveParams, {"gama": 1.0}, "task.toml", "controller.")
    with pytest.raises(ScenarioError) as bad_kd:
        from_table(AdaptiveParams, {"kd": -1.0}, "task.toml", "controller.")
    assert (
        str(bad_kd.value) == "task.toml: field 'controller.kd': must be positive [N s/m], got -1.0."
    )


def test_refuses_three_arms(three_arm_task: Assembly) -> None:
    """The paper's controller is for two arms: three are refused with a clear message."""
    with pytest.raises(ValueError, match="for two arms"):
        AdaptiveController(three_arm_task.team, three_arm_task.trajectory)


@pytest.mark.parametrize("task", TASKS)
def test_shipped_tasks_are_what_the_issue_asks(task: str) -> None:
    """Believed mass is half the truth, com 5 cm off, inertia wrong, >= 10 s of sines at 1 ms."""
    sc = load_scenario(task)
    assert sc.controller.type == "adaptive"
    assert sc.belief.mass == pytest.approx(0.5 * sc.object.mass)
    assert np.linalg.norm(sc.belief.com - sc.object.com) == pytest.approx(0.05)
    assert np.abs(sc.belief.inertia - sc.object.inertia).max() > 0.005
    assert sc.trajectory.type == "sines" and {s.axis for s in sc.trajectory.sines} == {
        "x",
        "y",
        "z",
        "rx",
        "ry",
        "rz",
    }
    assert sc.duration >= 10.0 and sc.dt == 0.001


def test_metrics_carry_estimates_and_force_errors() -> None:
    """--json metrics hold estimates, truth and the internal-force error (short run)."""
    m = run("adaptive_two_ur5", duration=0.3).metrics.to_dict()
    assert m["status"] == "ok"
    for key in ("mass_kg", "com_m", "inertia_kgm2"):
        assert key in m["estimates"] and key in m["truth"]
    assert m["truth"]["mass_kg"] == 3.0
    for key in (
        "internal_force_error_rms_N",
        "position_error_rms_first_m",
        "position_error_rms_last_m",
        "f_d_N",
    ):
        assert np.isfinite(m[key])


def _without_adaptation(sc: Scenario) -> Scenario:
    params = dataclasses.replace(sc.controller.params, adaptation=False)
    return dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, params=params))


@pytest.mark.slow
@pytest.mark.parametrize("task", TASKS)
def test_adaptation_meets_the_issue_targets(task: str) -> None:
    """Last-2-s error 10x below the first 2 s and below no adaptation; mass within 10 %; f_d tracked."""
    sc = load_scenario(task)
    m = run(sc).metrics.to_dict()
    off = run(_without_adaptation(sc)).metrics.to_dict()
    assert m["status"] == "ok" and off["status"] == "ok"
    assert m["saturated_ticks"] == 0
    assert m["position_error_rms_last_m"] <= 0.1 * m["position_error_rms_first_m"]
    assert m["position_error_rms_last_m"] < off["position_error_rms_last_m"]
    assert abs(m["estimates"]["mass_kg"] - m["truth"]["mass_kg"]) <= 0.1 * m["truth"]["mass_kg"]
    assert m["estimates_physically_consistent"]
    assert m["internal_force_error_rms_N"] <= 0.1 * m["f_d_N"]


@pytest.mark.slow
def test_adaptation_frozen_while_saturated():
    """A 16 kg box known exactly, beyond a Panda's torques: without the freeze the estimate
    runs away on clipped torques; with it, it stays at the truth."""
    import dataclasses
    from pathlib import Path

    from coop_qp.scenario.task_file import load_scenario

    task = load_scenario(Path(__file__).parents[1] / "data" / "heavy_ur5_panda_adaptive.toml")
    frozen = run(task).metrics.extra
    assert frozen["adaptation_frozen_ticks"] > 0
    assert abs(frozen["mass_estimate_kg"] - 16.0) < 0.5
    params = dataclasses.replace(task.controller.params, freeze_when_saturated=False)
    free = dataclasses.replace(task, controller=dataclasses.replace(task.controller, params=params))
    drifted = run(free).metrics.extra
    assert drifted["adaptation_frozen_ticks"] == 0
    # It drifts, but only as far as the set allows: a solid steel box at most, the centre
    # of mass inside the box (it ran to 115 kg, 0.4 m outside, before the box's set).
    assert 30.0 < drifted["mass_estimate_kg"] <= 8000.0 * 0.2 * 0.3 * 0.15 + 1e-9
    assert np.all(np.abs(drifted["estimates"]["com_m"]) <= [0.1, 0.15, 0.075])
    assert drifted["estimates_physically_consistent"]


@pytest.mark.slow
def test_estimate_under_saturation_keeps_its_mass_in_the_box():
    """A 10 kg box known exactly, near the wrist limits: with J >= 0 alone the estimate's
    centre of mass leaves the box (and the report, checking the box's set, says so); with the
    box's set (the default) it stays inside and the report says consistent."""
    import dataclasses
    from pathlib import Path

    from coop_qp.controllers.adaptive import MassSupport, estimate_support
    from coop_qp.models.regressor import is_physically_consistent
    from coop_qp.scenario.task_file import load_scenario

    task = load_scenario(Path(__file__).parents[1] / "data" / "ur5_panda_adaptive_10kg.toml")
    half = 0.5 * task.object.size
    inside = run(task)
    m = inside.metrics.extra
    assert np.all(np.abs(m["estimates"]["com_m"]) <= half * (1 + 1e-9))
    assert m["estimates_physically_consistent"]
    params = dataclasses.replace(task.controller.params, mass_support=MassSupport.ANY)
    free = dataclasses.replace(task, controller=dataclasses.replace(task.controller, params=params))
    anywhere = run(free)
    com = anywhere.metrics.extra["estimates"]["com_m"]
    assert np.any(np.abs(com) > half)
    box = estimate_support(task.controller.params, task.object.size)
    assert not is_physically_consistent(anywhere.log.extra["theta_hat"][-1], support=box)
