"""The generated task-file reference: every field the reader accepts is documented (and no
other), the controllers' and limits' tables come from their dataclasses, and the copy in
docs/tasks.md is current."""

from __future__ import annotations

import copy
import re
from pathlib import Path
from typing import Any

import pytest

from coop_qp.controllers.registry import controller_registry
from coop_qp.exceptions import ScenarioError
from coop_qp.params import describe
from coop_qp.scenario.reference import BEGIN, END, TASK_FIELDS, markdown, replace_block
from coop_qp.scenario.task_file import find_task, parse_scenario, read_task_data

DOCS = Path(__file__).resolve().parents[2] / "docs" / "tasks.md"
TABLES = {"object", "robots", "trajectory", "controller", "belief", "limits", "perturbations"}


def _allowed(where: list[Any]) -> set[str]:
    """The keys the reader allows in the table at ``where`` (a path into the parsed TOML of
    a task), read from its message for an unknown key."""
    data = read_task_data(find_task("adaptive_two_panda"))
    data = copy.deepcopy(data)
    node: Any = data
    for part in where:
        node = node[part]
    node["not_a_field"] = 1
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data, "t.toml")
    match = re.search(r"Allowed here: (.*)\.$", info.value.problem)
    assert match, info.value.problem
    return set(match.group(1).split(", "))


def _documented(table: str) -> set[str]:
    return {f.key for f in TASK_FIELDS if f.table == table}


@pytest.mark.parametrize(
    ("table", "where", "extra"),
    [
        ("", [], TABLES),
        ("object", ["object"], set()),
        ("robots", ["robots", 0], set()),
        ("robots.grasp", ["robots", 0, "grasp"], {"xyz", "rpy"}),
        ("trajectory", ["trajectory"], set()),
        ("trajectory.sines", ["trajectory", "sines", 0], set()),
        ("belief", ["belief"], set()),
    ],
)
def test_every_field_the_reader_accepts_is_documented(table, where, extra):
    """The reference lists exactly the keys the reader accepts in each hand-parsed table
    (sub-tables and a grasp's placement are documented where they are introduced)."""
    assert _documented(table) | extra == _allowed(where)


def test_controller_tables_come_from_the_parameter_dataclasses():
    """Every controller's section lists every field of its parameter dataclass with its
    default and unit, [controller] documents type and allocator, and the parameters are
    what the reader accepts beside them."""
    text = markdown()
    assert _documented("controller") == {"type", "allocator"}
    for name, entry in controller_registry().items():
        section = text.split(f'`[controller]` `type = "{name}"`')[1].split("### ")[0]
        for key, default, unit, _ in describe(entry.params):
            assert f"| `{key}` | `{default}` | {unit} |" in section
    # the reader's message for an unknown [controller] key lists the type's parameters
    params = {r[0] for r in describe(controller_registry()["adaptive"].params)}
    assert _allowed(["controller"]) == params


def test_docs_page_holds_the_current_reference():
    """docs/tasks.md's generated block is what the code generates now (regenerate with
    ``python -m coop_qp.scenario.reference docs/tasks.md``)."""
    text = DOCS.read_text(encoding="utf-8")
    assert BEGIN in text and END in text
    assert replace_block(text, markdown()) == text


def test_a_page_without_markers_is_refused():
    """Regenerating a page without the markers fails instead of appending or erasing."""
    with pytest.raises(ValueError, match="lacks the markers"):
        replace_block("# a page\n", markdown())


def test_perturbations_section_comes_from_its_dataclasses():
    """The [perturbations] section lists every field of Perturbations with its default and
    unit, and exactly the fields of one push (PushSpec)."""
    import dataclasses

    from coop_qp.scenario.perturbations import Perturbations, PushSpec
    from coop_qp.scenario.reference import PUSH_FIELDS

    section = markdown().split("### `[perturbations]`")[1].split("### ")[0]
    for key, default, _unit, _ in describe(Perturbations):
        if key != "pushes":
            assert f"| `{key}` | `{default}` |" in section, key
    assert {f.key for f in PUSH_FIELDS} == {f.name for f in dataclasses.fields(PushSpec)}
    assert all(f"| `{f.key}` |" in section for f in PUSH_FIELDS)
