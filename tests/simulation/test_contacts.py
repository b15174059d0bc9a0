"""Friction pads in MuJoCo: contact forces against the controller's prediction at rest, the
cone constraints of the QP allocator, and the physics of a grasp without squeeze."""

from __future__ import annotations

import numpy as np
import pytest

import coop_qp
from coop_qp.allocators.qp import QPAllocator
from coop_qp.models.contact import cone_margin, to_contact_frame
from coop_qp.models.team import TeamState
from coop_qp.scenario.assembly import assemble
from coop_qp.scenario.task_file import load_scenario
from coop_qp.spatial import wrench_shift

TASK = "two_panda_pads"


def test_qp_allocator_keeps_every_pad_inside_its_shrunk_cone():
    """The QP allocator's split sums to F_o and leaves each pad's grasp wrench at least the
    margin inside its cone, with at least the minimum normal force."""
    a = assemble(load_scenario(TASK), controller="augmented_object", allocator="qp")
    zero = tuple(np.zeros(r.nv) for r in a.arms)
    state = TeamState(q=tuple(a.q0), qd=zero)
    cmd, _, hands = a.controller.object_command(0.0, state)
    problem = cmd.problem
    allocator = QPAllocator()
    out = allocator.allocate(problem)
    assert out.info["qp_failed"] == 0.0
    np.testing.assert_allclose(out.wrenches.sum(axis=0), problem.F_o, atol=1e-6)
    settings = allocator.settings.cones
    for i, pad in enumerate(problem.pads):
        assert pad is not None
        F_c = wrench_shift(problem.point - problem.grasp_points[i]) @ (
            out.wrenches[i] - problem.own_wrenches[i]
        )
        w = to_contact_frame(hands[i].pose.rotation, F_c)
        assert cone_margin(pad.cone(), w) >= settings.margin - 1e-6
        assert w[2] >= settings.min_force - 1e-6


@pytest.mark.slow
def test_mujoco_pad_wrenches_match_the_qp_at_rest():
    """After settling, MuJoCo's pad wrenches equal the QP's planned grasp wrenches, their
    forces carry the object's weight, the penetration is micrometres, nothing slips."""
    result = coop_qp.run(TASK, controller="qp", duration=0.1)
    log = result.log
    assert log.status == "ok"
    planned = log.extra["qp_grasp_wrenches"]
    np.testing.assert_allclose(log.grasp_wrenches, planned, atol=1e-3)
    weight = log.object_mass * 9.81
    np.testing.assert_allclose(log.grasp_wrenches[:, :, 2].sum(axis=1), weight, rtol=1e-4)
    assert np.nanmax(log.extra["contact_penetration"]) < 5e-6
    assert np.std(log.extra["contact_normal_force"], axis=0).max() < 1e-3
    m = result.metrics.extra
    assert m["slip_max_m"] < 1e-4 and m["contact_lost_ticks"] == 0
    assert m["friction_margin_min"] == pytest.approx(0.2, abs=1e-3)  # the QP's margin
    assert set(m["contacts"]) == {"left", "right"}


@pytest.mark.slow
def test_non_squeezing_allocation_drops_the_box():
    """Without internal force, nothing presses the pads: the box slides out, grasp_lost."""
    result = coop_qp.run(TASK, controller="augmented_object", allocator="non_squeezing")
    assert result.metrics.status == "grasp_lost"
    assert result.metrics.status_detail.startswith("grasp_lost at t = ")
    assert result.log.t[-1] < 0.05
    assert result.metrics.extra["contact_lost_ticks"] >= 1


@pytest.mark.slow
def test_outer_loop_keeps_the_pads_in_their_cones_under_a_wrong_mass():
    """With the box 25 % heavier than believed, the cone holds on the model only (measured
    margin < 0) without the wrench feedback, and as measured (margin near 0.2) with it."""
    import dataclasses

    base = load_scenario(TASK)
    belief = dataclasses.replace(base.belief, mass=1.5)
    margins = {}
    for gain in (0.0, None):
        params = dataclasses.replace(base.controller.params, wrench_feedback=gain)
        scenario = dataclasses.replace(
            base, belief=belief, controller=dataclasses.replace(base.controller, params=params)
        )
        result = coop_qp.run(scenario, duration=0.2)
        assert result.metrics.status == "ok"
        margins[gain] = result.metrics.extra["friction_margin_min"]
    assert margins[0.0] < 0.0
    assert margins[None] > 0.15
