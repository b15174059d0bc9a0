"""Fuzzing the shipped task and robot files field by field: a bad value is named, never a crash.

Each example takes one shipped file, changes one field (a wrong type, NaN, inf, a negative,
a huge value, a missing key, an unknown key), writes it back as TOML and reads it the way
``coop-qp run`` does. It must either be refused with a :class:`CoopQPError` that names the
file (and, for a task, the field), or assemble into something that runs; a few examples are
run through the command line for a few ticks and must end with exit code 0, 1 or 2.
"""

from __future__ import annotations

import math
import os
import tomllib
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from coop_qp.arms.robot import Robot
from coop_qp.cli import main
from coop_qp.exceptions import CoopQPError, ScenarioError
from coop_qp.scenario.assembly import assemble
from coop_qp.scenario.task_file import load_scenario

ROOT = Path(__file__).parents[2]
TASKS = sorted((ROOT / "tasks").glob("*.toml"))
ROBOTS = sorted((ROOT / "robots").glob("*.toml"))
MISSING = object()  # the mutation that deletes the key

BAD_VALUES: list[Any] = [
    "text",
    "",
    True,
    [],
    [1.0, "a"],
    {"x": 1},
    math.nan,
    math.inf,
    -math.inf,
    -1,
    -1e9,
    0,
    1e300,
    3,
    [math.nan, 0.0, 0.0],
    [1e300, 1e300, 1e300],
    MISSING,
]


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f'"{k}" = {_toml_value(x)}' for k, x in v.items()) + "}"
    raise TypeError(v)


def dumps(doc: dict[str, Any]) -> str:
    """TOML text of a document: every top-level key as ``key = value`` (inline tables)."""
    return "".join(f'"{k}" = {_toml_value(v)}\n' for k, v in doc.items())


def _leaves(node: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every path to a value (tables and lists included) below ``node``."""
    out = [prefix] if prefix else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += _leaves(v, (*prefix, k))
    elif isinstance(node, list) and node and isinstance(node[0], dict | list):
        for i, v in enumerate(node):
            out += _leaves(v, (*prefix, i))
    return out


def _mutate(doc: dict[str, Any], path: tuple[Any, ...], value: Any) -> dict[str, Any]:
    import copy

    out = copy.deepcopy(doc)
    node: Any = out
    for key in path[:-1]:
        node = node[key]
    if value is MISSING:
        if isinstance(node, dict):
            del node[path[-1]]
        else:
            node.pop(path[-1])
    elif value == "__unknown__":
        (node[path[-1]] if isinstance(node[path[-1]], dict) else node)["colour"] = "red"
    else:
        node[path[-1]] = value
    return out


def _cases(files: list[Path]) -> st.SearchStrategy[tuple[Path, tuple[Any, ...], Any]]:
    docs = {f: tomllib.loads(f.read_text()) for f in files}
    return st.sampled_from(files).flatmap(
        lambda f: st.tuples(
            st.just(f),
            st.sampled_from(_leaves(docs[f])),
            st.sampled_from([*BAD_VALUES, "__unknown__"]),
        )
    )


FUZZ = settings(
    max_examples=int(os.environ.get("COOP_QP_FUZZ_EXAMPLES", "60")),
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


@FUZZ
@given(case=_cases(TASKS))
def test_mutated_task_files_are_named_or_assemble(case, tmp_path_factory):
    """A task file with one bad field is refused naming the file and the field, or assembles."""
    source, path, value = case
    doc = _mutate(tomllib.loads(source.read_text()), path, value)
    file = tmp_path_factory.mktemp("task") / source.name
    file.write_text(dumps(doc))
    try:
        assemble(load_scenario(file))
    except ScenarioError as exc:
        assert exc.path == str(file), str(exc)
        assert exc.field, f"no field named: {exc}"
        assert str(exc).startswith(f"{file}: field '{exc.field}': ")
    except CoopQPError as exc:
        pytest.fail(f"{type(exc).__name__} does not name the task file's field: {exc}")


@FUZZ
@given(case=_cases(ROBOTS))
def test_mutated_robot_files_are_named_or_load(case, tmp_path_factory, monkeypatch):
    """A robot file with one bad field is refused naming the file, or builds a valid arm."""
    source, path, value = case
    doc = _mutate(tomllib.loads(source.read_text()), path, value)
    folder = tmp_path_factory.mktemp("robots")
    file = folder / source.name
    file.write_text(dumps(doc))
    monkeypatch.setenv("COOP_QP_ROBOT_PATH", str(folder))
    try:
        robot = Robot(source.stem)
    except CoopQPError as exc:
        assert str(file) in str(exc) or repr(source.stem) in str(exc), str(exc)
        return
    assert robot.limits.torque.shape == (robot.nv,)


@settings(max_examples=4, deadline=None, derandomize=True)
@given(case=_cases([ROOT / "tasks" / "two_panda_box.toml", ROOT / "tasks" / "two_ur5_box.toml"]))
def test_mutated_task_runs_end_with_an_exit_code(case, tmp_path_factory):
    """Through the command line, a mutated task exits 0, 1 or 2 (never 3, never a traceback)."""
    source, path, value = case
    doc = _mutate(tomllib.loads(source.read_text()), path, value)
    file = tmp_path_factory.mktemp("run") / source.name
    file.write_text(dumps(doc))
    assert main(["run", str(file), "-q", "--duration", "0.02"]) in (0, 1, 2)
