"""Assembly: an allocator named for a controller that uses none is an error that says so;
the task file's own allocator stays accepted."""

from __future__ import annotations

import re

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
