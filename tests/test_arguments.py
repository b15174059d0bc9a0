"""Misuse of the Python API is the package's own error, naming the argument."""

from __future__ import annotations

import pytest

import coop_qp
from coop_qp.exceptions import CoopQPError, OptionError, SweepSpecError
from coop_qp.simulation.log import RunLog
from coop_qp.studies.compare import compare
from coop_qp.studies.stress import stress
from coop_qp.studies.sweep import resolve_strategies, run_sweep


def _cases(tmp_path):
    store = tmp_path / "s.jsonl"
    return [
        (lambda: coop_qp.run(123), "task: must be a file name (a str or a Path), got 123."),
        (lambda: coop_qp.run(None), "task: must be a file name (a str or a Path), got None."),
        (lambda: coop_qp.run(controller=5), "controller: must be a name (a str) or None, got 5."),
        (
            lambda: coop_qp.run(allocator=["alpha"]),
            "allocator: must be a name (a str) or None, got ['alpha'].",
        ),
        (lambda: coop_qp.run(observers=5), "observers: must be a list of run observers, got 5."),
        (lambda: coop_qp.run(limits="x"), "limits: must be a StatusLimits or None, got 'x'."),
        (lambda: coop_qp.Robot(5), "model_name: must be a name (a str) or None, got 5."),
        (
            lambda: coop_qp.Robot("panda", base="x"),
            "base: must be a pinocchio.SE3 or None, got 'x'.",
        ),
        (lambda: coop_qp.Robot("panda", name=5), "name: must be a name (a str) or None, got 5."),
        (lambda: coop_qp.load_scenario(5), "task: must be a file name (a str or a Path), got 5."),
        (
            lambda: stress("two_panda_box", 5, 1.0, 2.0, store, progress=False),
            "field: must be a dotted field name (a str), got 5.",
        ),
        (
            lambda: stress("two_panda_box", "object.mass", 1.0, 2.0, store, workers=10**6),
            "workers: must be from 1 to",
        ),
        (
            lambda: run_sweep("two_panda_box", "object.mass", [None], store, progress=False),
            "values: must be a list of finite numbers, got None in it.",
        ),
        (
            lambda: run_sweep("two_panda_box", "object.mass", [1.0], 5, progress=False),
            "store: must be a file name (a str or a Path), got 5.",
        ),
        (lambda: RunLog.load(5), "path: must be a file name (a str or a Path), got 5."),
    ]


def test_wrong_argument_types_raise_option_errors_naming_the_argument(tmp_path):
    """Each misuse raises OptionError (a CoopQPError and a ValueError) with its message."""
    for call, message in _cases(tmp_path):
        with pytest.raises(OptionError) as info:
            call()
        assert isinstance(info.value, CoopQPError | ValueError)
        assert str(info.value).startswith(message), (str(info.value), message)


def test_a_string_of_strategy_names_is_a_list_not_letters():
    """``allocators="alpha"`` is the allocator alpha, not 'a', 'l', ...; an empty name and
    a non-list are refused."""
    sc = coop_qp.load_scenario("two_panda_box")
    names = [s.name for s in resolve_strategies(sc, allocators="alpha,equal")]
    assert names == ["alpha", "equal"]
    assert [s.name for s in resolve_strategies(sc, allocators="alpha")] == ["alpha"]
    with pytest.raises(SweepSpecError, match="has an empty name"):
        resolve_strategies(sc, allocators=",")
    with pytest.raises(SweepSpecError, match="must be a list of names"):
        compare("two_panda_box", allocators=5)
