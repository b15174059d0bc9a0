"""benchmarks/bench_tick.py: a row that asks for a compiled path the controller declined is
marked, not reported as compiled."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from typing import Any

import numpy as np

from coop_qp.kernels import JIT
from coop_qp.models.team import TeamState
from coop_qp.scenario.assembly import assemble
from coop_qp.scenario.task_file import load_scenario

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_tick.py"
_spec = importlib.util.spec_from_file_location("bench_tick", _PATH)
assert _spec is not None and _spec.loader is not None
bench = importlib.util.module_from_spec(_spec)
sys.modules["bench_tick"] = bench  # its dataclasses look their module up
_spec.loader.exec_module(bench)


def _state(a: Any) -> TeamState:
    return TeamState(tuple(a.q0), tuple(q * 0.0 for q in a.q0))


def test_declined_names_the_refusal_the_fallback_ticks_or_nothing():
    """A covered controller that computed every tick compiled: nothing to report; an
    configuration the compiled path does not cover (qp_minimax on pads): its refusal; a tick the compiled path
    declined: counted and named; a row that asks for no compiled path: nothing."""
    sc = load_scenario("two_panda_box")
    covered = assemble(sc).controller
    covered.reset(_state(assemble(sc)))
    covered.compute(0.0, _state(assemble(sc)))
    assert bench.declined(covered) == (None if JIT else covered.fast_path_refusal)
    pads = assemble(load_scenario("two_panda_pads"), controller="qp_minimax").controller
    assert bench.declined(pads) == (
        "friction grasps (cone rows and the wrench feedback)"
        if JIT
        else "the kernels are not compiled (numba missing or COOP_QP_NO_JIT=1)"
    )
    if JIT:
        ctrl: Any = assemble(sc).controller
        ctrl.fast.compute = lambda t, state: None  # the compiled path declines every tick
        ctrl.compute(0.0, _state(assemble(sc)))
        assert bench.declined(ctrl) == "augmented_object declined 1 ticks (the reference ran)"
    assert bench.declined(None) is None
    row = bench.row("augmented_object", "qp", 2, np.ones(3))
    assert bench.row_name(row) == "augmented_object/qp, 2 arms"
