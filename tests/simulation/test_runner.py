"""The closed loop's record of which code computed the ticks (compiled path or reference)."""

from __future__ import annotations

from typing import Any

from coop_qp.api import make_scene, run
from coop_qp.controllers.controller import NO_COMPILED_PATH, Controller, ControlOutput
from coop_qp.kernels import JIT
from coop_qp.metrics import compute_metrics, path_notice
from coop_qp.models.team import TeamState
from coop_qp.scenario.assembly import assemble
from coop_qp.scenario.task_file import load_scenario
from coop_qp.simulation.runner import LoopSettings, run_closed_loop


def test_a_default_run_records_its_compiled_path_and_no_reference_tick():
    """The default task's run names its compiled path and counts no reference tick (without
    numba: no path, the reason, and every tick by the reference)."""
    m = run("two_panda_box", duration=0.05).metrics
    if JIT:
        assert (m.fast_path, m.fast_path_refusal, m.reference_ticks) == ("augmented_object", None, 0)
        assert path_notice(m) is None
    else:
        assert m.fast_path is None and "not compiled" in (m.fast_path_refusal or "")
        assert m.reference_ticks == m.ticks == 50


def test_a_declined_configuration_counts_every_tick_as_reference():
    """A configuration the compiled path does not cover (``qp_minimax`` on friction pads):
    no path, the reason, every tick of the run counted, and the notice says why and what a
    tick cost."""
    m = run("two_panda_pads", controller="qp_minimax", duration=0.04).metrics
    assert m.fast_path is None and m.reference_ticks == m.ticks == 40
    assert m.fast_path_refusal
    notice = path_notice(m)
    assert notice is not None and notice.startswith("no compiled path ran: ")
    assert f"{m.tick_time_median_us:.0f} us a tick (median) over 40 ticks" in notice


def test_ticks_the_compiled_path_declines_are_counted_for_this_run_only():
    """A compiled path that declines every third tick: the run counts exactly those ticks
    (not the ones the controller computed before the run), and the notice gives the share."""
    a = assemble(load_scenario("two_panda_box"))
    ctrl: Any = a.controller
    ctrl.reference_ticks = 7  # ticks of an earlier use of the same controller
    if ctrl.fast is not None:
        compiled = ctrl.fast.compute
        calls = [0]

        def every_third_declined(t: float, state: TeamState) -> Any:
            calls[0] += 1
            return None if calls[0] % 3 == 0 else compiled(t, state)

        ctrl.fast.compute = every_third_declined
    log = run_closed_loop(make_scene(a), ctrl, a.q0, LoopSettings(0.03), task="two_panda_box")
    m = compute_metrics(log)
    assert log.ticks == 30
    if JIT:
        assert log.fast_path == "augmented_object" and log.reference_ticks == 10
        assert path_notice(m) == (
            f"10 of 30 ticks ran the readable reference code: the compiled path augmented_object "
            f"declined them (an edge case such as a singular matrix); the run's ticks took "
            f"{m.tick_time_median_us:.0f} us a tick (median)."
        )
    else:
        assert log.fast_path is None and log.reference_ticks == 30


def test_a_controller_that_declares_no_path_is_reported_as_having_none():
    """A controller with the base class's defaults runs with no compiled path, the default
    reason, and zero counted reference ticks (it counts none of its own)."""
    a = assemble(load_scenario("two_panda_box"))
    inner = a.controller

    class Plain(Controller):
        name = "plain"

        def compute(self, t: float, state: TeamState) -> ControlOutput:
            return inner.compute(t, state)

    log = run_closed_loop(make_scene(a), Plain(), a.q0, LoopSettings(0.01), task="two_panda_box")
    assert (log.fast_path, log.fast_path_refusal, log.reference_ticks) == (
        None,
        NO_COMPILED_PATH,
        0,
    )
    assert path_notice(compute_metrics(log)) is not None
