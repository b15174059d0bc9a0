"""Stress sweeps write each run as it finishes and resume after a crash."""

from __future__ import annotations

import json
from types import SimpleNamespace

import pytest

from coop_qp.exceptions import ScenarioError
from coop_qp.sweep import read_sweep, run_sweep


class _FakeRunner:
    """Records the scenarios it is given; raises KeyboardInterrupt on call number ``stop``."""

    def __init__(self, stop: int | None = None) -> None:
        self.calls: list[tuple[float, str | None]] = []
        self.stop = stop

    def __call__(self, scenario, controller=None, allocator=None):
        if self.stop is not None and len(self.calls) + 1 == self.stop:
            raise KeyboardInterrupt
        self.calls.append((scenario.object.mass, allocator))
        metrics = SimpleNamespace(to_dict=lambda: {"status": "ok", "mass": scenario.object.mass})
        return SimpleNamespace(metrics=metrics)


def test_sweep_survives_an_interrupt_and_resumes(tmp_path):
    """Interrupted at the 4th run, the 3 finished runs are on disk; rerunning does the other
    3 only, and each value reaches the scenario (validated) as the swept field."""
    out = tmp_path / "sweep.jsonl"
    first = _FakeRunner(stop=4)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(
            "two_panda_box",
            "object.mass",
            [1.0, 2.0, 3.0],
            out,
            allocators=["alpha", "equal"],
            runner=first,
            progress=False,
        )
    assert len(read_sweep(out)) == 3
    second = _FakeRunner()
    new, skipped = run_sweep(
        "two_panda_box",
        "object.mass",
        [1.0, 2.0, 3.0],
        out,
        allocators=["alpha", "equal"],
        runner=second,
        progress=False,
    )
    assert (new, skipped) == (3, 3)
    rows = read_sweep(out)
    assert sorted((r["sweep_value"], json.loads(r["sweep_key"])[2]) for r in rows) == [
        (m, a) for m in (1.0, 2.0, 3.0) for a in ("alpha", "equal")
    ]
    assert all(r["mass"] == r["sweep_value"] for r in rows)


def test_a_line_cut_by_a_crash_is_redone(tmp_path):
    """A truncated last line does not count as done."""
    out = tmp_path / "sweep.jsonl"
    run_sweep("two_panda_box", "object.mass", [1.0], out, runner=_FakeRunner(), progress=False)
    out.write_text(out.read_text() + '{"sweep_key": "[2.0, nu')
    runner = _FakeRunner()
    run_sweep("two_panda_box", "object.mass", [1.0, 2.0], out, runner=runner, progress=False)
    assert [c[0] for c in runner.calls] == [2.0]


def test_bad_sweep_field_and_value_are_named(tmp_path):
    """A field that does not exist, or a value the task refuses, names the field."""
    with pytest.raises(ScenarioError, match="field 'objekt': no such field to sweep"):
        run_sweep(
            "two_panda_box",
            "objekt.mass",
            [1.0],
            tmp_path / "a.jsonl",
            runner=_FakeRunner(),
            progress=False,
        )
    with pytest.raises(
        ScenarioError, match=r"field 'object.mass': must be positive \[kg\], got -1.0"
    ):
        run_sweep(
            "two_panda_box",
            "object.mass",
            [-1.0],
            tmp_path / "b.jsonl",
            runner=_FakeRunner(),
            progress=False,
        )
