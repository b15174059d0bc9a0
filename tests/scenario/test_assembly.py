"""Assembly: an allocator named for a controller that uses none is an error that says so;
the task file's own allocator stays accepted."""

from __future__ import annotations

import re

import numpy as np
import pytest

from coop_qp.exceptions import AllocatorNotUsedError
from coop_qp.scenario.assembly import assemble
from coop_qp.scenario.task_file import load_scenario


@pytest.mark.parametrize("controller", ["qp", "qp_minimax", "adaptive"])
def test_an_allocator_for_a_non_allocating_controller_is_an_error(controller):
    """``allocator=`` with qp, qp_minimax or adaptive raises, naming the controller and
    listing the controllers that allocate."""
    with pytest.raises(AllocatorNotUsedError) as info:
        assemble(load_scenario("two_panda_box"), controller, "min_torque")
    assert str(info.value) == (
        f"controller {controller!r} does not use an allocator, so allocator 'min_torque' "
        "would be ignored. Controllers that use one: augmented_object. "
        "Drop the allocator, or choose one of those controllers."
    )
    assert info.value.controller == controller
    assert info.value.allocating == ["augmented_object"]


def test_the_task_files_allocator_is_accepted():
    """heavy_two_panda is a qp task whose file names allocator = "alpha": it assembles, and
    with --controller augmented_object that allocator is used; an explicit allocator for the
    task's own qp controller is the error."""
    scenario = load_scenario("heavy_two_panda")
    assert scenario.controller.type == "qp" and scenario.controller.allocator == "alpha"
    assert not hasattr(assemble(scenario).controller, "allocator")
    assert assemble(scenario, "augmented_object").controller.allocator.name == "alpha"
    assert assemble(scenario, "augmented_object", "pinv").controller.allocator.name == "pinv"
    with pytest.raises(AllocatorNotUsedError, match=re.escape("controller 'qp' does not use")):
        assemble(scenario, allocator="alpha")


def test_a_remembered_ik_solution_is_a_fresh_solve_bit_for_bit(monkeypatch):
    """cached_ik returns the fresh solve's joint positions exactly, solves once per arm and
    target, and a copy that the caller may change."""
    from coop_qp.scenario import assembly
    from coop_qp.scenario.ik import solve_ik

    sc = load_scenario("two_ur5_box")
    arms = assemble(sc).arms
    monkeypatch.setattr(assembly, "_IK_CACHE", {})
    target = sc.object_pose.se3() * sc.arms[0].grasp.se3()
    fresh = solve_ik(arms[0], target, arms[0].home)
    calls = []
    monkeypatch.setattr(assembly, "solve_ik", lambda *a: calls.append(1) or solve_ik(*a))
    first = assembly.cached_ik(arms[0], target)
    first[:] = 0.0
    again = assembly.cached_ik(arms[0], target)
    assert np.array_equal(again, fresh) and len(calls) == 1
    other = sc.object_pose.se3() * sc.arms[1].grasp.se3()
    assert np.array_equal(
        assembly.cached_ik(arms[1], other), solve_ik(arms[1], other, arms[1].home)
    )
    assert len(calls) == 2


def test_a_run_with_remembered_ik_equals_a_first_run(monkeypatch):
    """A perturbed run after others of the task (IK remembered) logs the same arrays and
    metrics, bit for bit, as the same run in a process that has solved nothing yet."""
    import coop_qp
    from coop_qp.scenario import assembly

    def arrays(result):
        log = result.log
        m = {k: v for k, v in result.metrics.to_dict().items() if "time" not in k}
        series = [log.t, *log.q, *log.qd, *log.tau, log.object_pose, log.grasp_wrenches]
        return m, series + [v for _, v in sorted(log.extra.items())], log.perturbations

    monkeypatch.setattr(assembly, "_IK_CACHE", {})
    cold = coop_qp.run("perturbed_two_panda", duration=0.05, seed=4)
    coop_qp.run("perturbed_two_panda", duration=0.05, seed=5)
    assert len(assembly._IK_CACHE) == 2
    warm = coop_qp.run("perturbed_two_panda", duration=0.05, seed=4)
    (m_cold, s_cold, p_cold), (m_warm, s_warm, p_warm) = arrays(cold), arrays(warm)
    assert m_cold == m_warm and p_cold == p_warm
    assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip(s_cold, s_warm, strict=True))
