"""Sweeps write each run to the store as it finishes, resume, and refuse bad specifications."""

from __future__ import annotations

import json
import multiprocessing
from pathlib import Path
from typing import Any

import pytest

from coop_qp.exceptions import ScenarioError, SweepSpecError, UnknownNameError
from coop_qp.studies.store import RunStore
from coop_qp.studies.sweep import (
    RunSpec,
    execute,
    load_task_data,
    override,
    parse_values,
    parse_vary,
    read_sweep,
    resolve_strategies,
    run_sweep,
)


class _FakeRunner:
    """Records the points it is given (the scenario is built, so values are validated);
    raises KeyboardInterrupt on call number ``stop``."""

    def __init__(self, stop: int | None = None) -> None:
        self.calls: list[tuple[float, str | None]] = []
        self.stop = stop

    def __call__(self, spec: RunSpec) -> dict[str, Any]:
        if self.stop is not None and len(self.calls) + 1 == self.stop:
            raise KeyboardInterrupt
        scenario = spec.scenario()
        self.calls.append((scenario.object.mass, spec.allocator))
        return {
            "store_key": spec.key,
            "sweep_value": spec.value,
            "allocator": spec.allocator,
            "status": "ok",
            "mass": scenario.object.mass,
        }


def _sweep(out: Path, values: list[float], runner: _FakeRunner, **kw: Any) -> Any:
    return run_sweep(
        "two_panda_box", "object.mass", values, out, run_fn=runner, progress=False, **kw
    )


def test_sweep_survives_an_interrupt_and_resumes(tmp_path):
    """Interrupted at the 4th run, the 3 finished runs are in the store; rerunning does the
    other 3 only, and each value reaches the scenario (validated) as the swept field."""
    out = tmp_path / "sweep.jsonl"
    with pytest.raises(KeyboardInterrupt):
        _sweep(out, [1.0, 2.0, 3.0], _FakeRunner(stop=4), allocators=["alpha", "equal"])
    assert len(read_sweep(out)) == 3
    second = _FakeRunner()
    result = _sweep(out, [1.0, 2.0, 3.0], second, allocators=["alpha", "equal"])
    assert (result.new, result.cached) == (3, 3) and len(second.calls) == 3
    rows = result.records
    assert sorted((r["sweep_value"], r["allocator"]) for r in rows) == [
        (m, a) for m in (1.0, 2.0, 3.0) for a in ("alpha", "equal")
    ]
    assert all(r["mass"] == r["sweep_value"] for r in rows)


def test_a_line_cut_by_a_crash_is_repaired_not_glued(tmp_path):
    """A half-written last line is not a run: the run is redone and the new record starts
    on its own line (the torn bytes are cut off)."""
    out = tmp_path / "sweep.jsonl"
    _sweep(out, [1.0], _FakeRunner())
    out.write_text(out.read_text() + '{"store_key": "abc", "sweep_value": 2.0, "sta')
    runner = _FakeRunner()
    _sweep(out, [1.0, 2.0], runner)
    assert [c[0] for c in runner.calls] == [2.0]
    lines = out.read_text().splitlines()
    assert len(lines) == 2 and all(json.loads(line)["status"] == "ok" for line in lines)


def test_another_task_or_field_in_the_same_store_is_run_not_reused(tmp_path):
    """The key hashes the task content and the field: the same values of another field, or
    of an edited task, are new runs, and a sweep reports only its own records."""
    out = tmp_path / "sweep.jsonl"
    _sweep(out, [1.0, 2.0], _FakeRunner())
    runner = _FakeRunner()
    result = run_sweep(
        "two_panda_box", "trajectory.time", [1.0, 2.0], out, run_fn=runner, progress=False
    )
    assert result.new == 2 and len(runner.calls) == 2
    assert [r["sweep_value"] for r in result.records] == [1.0, 2.0]
    path, data = load_task_data("two_panda_box")
    edited = tmp_path / "edited.toml"
    edited.write_text(path.read_text().replace("duration = 3.0", "duration = 2.0"))
    runner = _FakeRunner()
    run_sweep(edited, "object.mass", [1.0, 2.0], out, run_fn=runner, progress=False)
    assert len(runner.calls) == 2


def _append_many(path: str, start: int) -> None:
    store = RunStore(path)
    for k in range(40):
        store.append({"store_key": f"k{(start + k) % 60}", "n": k})


def test_two_processes_appending_to_one_store_write_each_key_once(tmp_path):
    """Two processes appending overlapping keys at once: every key once, every line whole."""
    path = str(tmp_path / "s.jsonl")
    ctx = multiprocessing.get_context("spawn")
    procs = [ctx.Process(target=_append_many, args=(path, s)) for s in (0, 20)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(60)
    lines = Path(path).read_text().splitlines()
    keys = [json.loads(line)["store_key"] for line in lines]
    assert sorted(keys) == sorted(f"k{k}" for k in range(60))


def test_a_point_that_cannot_be_built_is_recorded_and_the_sweep_goes_on(tmp_path):
    """A negative mass (refused by the task's checks) and a mass MuJoCo refuses are recorded
    as 'invalid' with the message; the next value runs."""
    path, data = load_task_data("two_panda_box")
    bad = execute(RunSpec(data, str(path), "object.mass", -1.0, "augmented_object", "alpha"))
    assert bad["status"] == "invalid"
    assert bad["status_detail"].endswith("field 'object.mass': must be positive [kg], got -1.0.")
    # Validation passes a mass of 1e-12 kg; MuJoCo refuses its inertia: invalid too.
    tiny = execute(RunSpec(data, str(path), "object.mass", 1e-12, "augmented_object", "alpha"))
    assert tiny["status"] == "invalid"
    assert tiny["status_detail"].startswith("MuJoCo refuses the team's model (")
    out = tmp_path / "s.jsonl"
    result = run_sweep(
        "two_panda_box", "object.mass", [-1.0, 2.0], out, duration=0.02, progress=False
    )
    assert [r["status"] for r in result.records] == ["invalid", "ok"]
    assert result.records[1]["ticks"] == 20


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("1:6", "values '1:6': a:b:n needs three parts (from:to:count), e.g. 1:6:6."),
        ("a,b", "values 'a,b': 'a' is not a number."),
        ("1:6:-2", "values '1:6:-2': the count -2 must be a whole number from 2 to 100000."),
        ("1:6:2.5", "values '1:6:2.5': the count 2.5 must be a whole number from 2 to 100000."),
        (
            "",
            "values '': is empty; give a:b:n (n values from a to b, e.g. 1:6:6) or v1,v2,... "
            "(e.g. 1,2.5,4).",
        ),
        ("1,inf", "values '1,inf': 'inf' is not a finite number."),
    ],
)
def test_bad_values_are_named(text, message):
    """Every malformed value list gets its own message (a CoopQPError, exit 2 in the CLI)."""
    with pytest.raises(SweepSpecError) as info:
        parse_values(text)
    assert str(info.value) == message


def test_values_and_ranges_parse():
    """a:b:n includes both ends; FIELD=LO:HI splits at '=' and ':'."""
    assert parse_values("1:3:3") == [1.0, 2.0, 3.0]
    assert parse_values("1, 2.5") == [1.0, 2.5]
    assert parse_vary("object.mass=1:12") == ("object.mass", 1.0, 12.0)
    with pytest.raises(SweepSpecError, match=r"LO \(5\) must be below HI \(1\)"):
        parse_vary("object.mass=5:1")
    with pytest.raises(SweepSpecError, match="give FIELD=LO:HI, e.g. object.mass=1:12"):
        parse_vary("object.mass")


@pytest.mark.parametrize(
    ("field", "message"),
    [
        ("objekt.mass", "field 'objekt': no such field to sweep in this task."),
        (
            "robots.0.base.xyz.7",
            "field 'robots.0.base.xyz.7': index 7 is out of range: robots.0.base.xyz has 3 "
            "entries (0 to 2).",
        ),
        ("robots.0.model", "field 'robots.0.model': is 'panda', not a number"),
        ("object", "field 'object': is a table, not a number"),
        (
            "robots.left",
            "field 'robots.left': is a list position: give an index from 0 to 1, or * for every "
            "entry.",
        ),
        ("object.*.x", "field 'object.*': '*' stands for every entry of a list; this is not one."),
    ],
)
def test_bad_fields_are_named(field, message):
    """A field that is not one number of the task names the field and what is there."""
    path, data = load_task_data("two_panda_box")
    with pytest.raises(ScenarioError) as info:
        override(data, field, 1.0, path)
    assert message in str(info.value)


def test_a_star_varies_every_entry_together():
    """``robots.*.grasp.friction`` sets every pad's friction, e.g. to stress on mu."""
    path, data = load_task_data("two_panda_pads")
    new = override(data, "robots.*.grasp.friction", 0.3, path)
    assert [r["grasp"]["friction"] for r in new["robots"]] == [0.3, 0.3]
    assert [r["grasp"]["friction"] for r in data["robots"]] == [0.8, 0.8]


def test_override_sets_one_number_and_keeps_the_original():
    """The copy has the new value; the parsed task is untouched."""
    path, data = load_task_data("two_panda_box")
    new = override(data, "robots.1.base.xyz.0", 0.25, path)
    assert new["robots"][1]["base"]["xyz"][0] == 0.25
    assert data["robots"][1]["base"]["xyz"][0] == 0.0


def test_strategy_names_are_checked_before_anything_runs():
    """A bogus allocator in a list is refused by name; allocators on a controller that does
    not allocate are refused with the fix."""
    from coop_qp.scenario.task_file import load_scenario

    sc = load_scenario("two_panda_box")
    with pytest.raises(UnknownNameError, match="unknown allocator 'bogus'"):
        resolve_strategies(sc, None, ["alpha", "equal", "bogus"])
    with pytest.raises(SweepSpecError, match="add --controllers augmented_object"):
        resolve_strategies(sc, ["qp"], ["alpha"])
    names = [s.name for s in resolve_strategies(sc, ["augmented_object", "qp"], None)]
    assert names[-1] == "qp" and {"alpha", "equal"} <= set(names)
