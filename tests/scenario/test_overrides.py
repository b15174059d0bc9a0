"""Overrides of task fields by dotted path (``--set FIELD=VALUE``, ``overrides={...}``): values
parsed as TOML, set in a copy, validated by the task-file reader with its own messages, and
recorded in the scenario and the run's provenance."""

from __future__ import annotations

import json
import re
import shutil

import pytest

from coop_qp.exceptions import OptionError, ScenarioError
from coop_qp.scenario.overrides import (
    apply_overrides,
    parse_assignment,
    parse_assignments,
    parse_value,
)
from coop_qp.scenario.task_file import find_task, load_scenario, read_task_data


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("3.5", 3.5),
        ("3", 3),
        ("true", True),
        ('"qp"', "qp"),
        ("qp", "qp"),
        ("non_squeezing", "non_squeezing"),
        ("[0.3, 0.2, 0.2]", [0.3, 0.2, 0.2]),
        ("{ xyz = [0, 0, 0.1] }", {"xyz": [0, 0, 0.1]}),
    ],
)
def test_values_are_read_as_toml_and_a_bare_word_is_a_string(text, value):
    """A value reads as the same text would in a task file; a bare word is a string."""
    assert parse_value(text) == value


def test_bad_assignments_name_the_option_and_the_fix():
    """No '=', an empty value or a value that is not TOML is an OptionError with an example."""
    with pytest.raises(OptionError) as info:
        parse_assignment("object.mass")
    assert str(info.value) == (
        "--set: 'object.mass': give FIELD=VALUE, e.g. object.mass=3.5 or controller.type=qp."
    )
    with pytest.raises(OptionError, match="the value is empty"):
        parse_assignment("object.mass=")
    with pytest.raises(OptionError, match=r"the value is not TOML \(.*\); give a number"):
        parse_assignment("object.size=[0.3, 0.2")


def test_a_later_assignment_of_the_same_field_wins():
    """Repeated --set options apply in order; the last one for a field is kept."""
    got = parse_assignments(["object.mass=2", "dt=0.002", "object.mass=4"])
    assert got == {"dt": 0.002, "object.mass": 4}


def test_apply_sets_values_creates_fields_and_keeps_the_original():
    """Overrides set numbers, strings, lists and every entry of a list (``*``); a field the
    file leaves unset is created; the parsed task itself is untouched."""
    path = find_task("two_panda_pads")
    data = read_task_data(path)
    new = apply_overrides(
        data,
        {
            "object.size": [0.3, 0.2, 0.2],
            "controller.type": "qp",
            "robots.*.grasp.friction": 0.5,
            "belief.mass": 2.5,
        },
        path,
    )
    assert new["object"]["size"] == [0.3, 0.2, 0.2]
    assert new["controller"]["type"] == "qp"
    assert [r["grasp"]["friction"] for r in new["robots"]] == [0.5, 0.5]
    assert new["belief"] == {"mass": 2.5}
    assert "belief" not in data and [r["grasp"]["friction"] for r in data["robots"]] == [0.8, 0.8]


def test_a_path_that_cannot_exist_is_named():
    """An index out of range or a walk through a number names the field and the overrides."""
    path = find_task("two_panda_box")
    data = read_task_data(path)
    with pytest.raises(ScenarioError) as info:
        apply_overrides(data, {"robots.5.model": "ur5"}, path)
    assert str(info.value) == (
        f"{path}: field 'robots.5': index 5 is out of range: robots has 2 entries (0 to 1). "
        f'(with the overrides robots.5.model = "ur5")'
    )
    with pytest.raises(ScenarioError, match=r"field 'object.mass': is 2.0, not a table or a list"):
        apply_overrides(data, {"object.mass.x": 1.0}, path)


@pytest.mark.parametrize(
    ("field", "value", "in_file"),
    [
        ("object.mass", -1.0, "mass = -1.0"),
        ("object.mas", 3.0, "mas = 3.0"),
        ("controller.allocator", "alpah", 'allocator = "alpah"'),
    ],
)
def test_an_override_gets_the_message_of_the_same_value_in_the_file(
    tmp_path, field, value, in_file
):
    """An override is refused with the reader's message for the same value written in the
    task file, followed by the overrides; the file is named."""
    src = find_task("two_panda_box")
    text = src.read_text()
    key = field.split(".")[1]
    edited = re.sub(rf"^{key} = .*$", in_file, text, count=1, flags=re.MULTILINE)
    if edited == text:  # the file does not set it: add it to its table
        table = field.split(".")[0]
        edited = text.replace(f"[{table}]\n", f"[{table}]\n{in_file}\n", 1)
    bad = tmp_path / "two_panda_box.toml"
    bad.write_text(edited)
    good = tmp_path / "good.toml"
    shutil.copy(src, good)
    with pytest.raises(ScenarioError) as from_file:
        load_scenario(bad)
    with pytest.raises(ScenarioError) as from_override:
        load_scenario(good, {field: value})
    note = f" (with the overrides {field} = {json.dumps(value)})"
    assert from_override.value.field == from_file.value.field
    assert from_override.value.problem == from_file.value.problem + note
    assert str(from_override.value).startswith(f"{good}: field '{from_file.value.field}': ")


def test_overrides_are_validated_and_recorded_in_the_scenario():
    """The scenario has the overridden values, parsed into their types, and the overrides."""
    sc = load_scenario(
        "two_panda_box",
        {"object.mass": 3, "controller.type": "qp", "trajectory.time": 1.5},
    )
    assert sc.object.inertial.mass == 3.0 and isinstance(sc.object.inertial.mass, float)
    assert sc.controller.type == "qp" and sc.trajectory.time == 1.5
    assert dict(sc.overrides) == {"object.mass": 3, "controller.type": "qp", "trajectory.time": 1.5}
    assert load_scenario("two_panda_box").overrides == ()
