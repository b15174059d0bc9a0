"""Dotted paths into a task file: ``object.mass``, ``robots.0.base.xyz.2``, ``robots.*.grasp``.

The one home for addressing a field of a parsed (not yet validated) task file. ``coop-qp
sweep`` and ``coop-qp stress`` vary a number at such a path (:func:`check_field`,
:func:`set_number`); ``--set FIELD=VALUE`` and ``overrides={...}`` of the Python API set any
value at one (:func:`parse_assignment`, :func:`apply_overrides`). Either way the result is a
modified copy of the parsed TOML, which the task-file reader then validates like a file:
an override gets the same messages as the same value written in the file.

A position in a list is its index (``robots.1``); ``*`` stands for every entry
(``robots.*.grasp.friction`` is every arm's pad friction).
"""

from __future__ import annotations

import copy
import dataclasses
import json
import re
import tomllib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from coop_qp.exceptions import OptionError, ScenarioError
from coop_qp.scenario.perturbations import Perturbations

SET_EXAMPLE = "give FIELD=VALUE, e.g. object.mass=3.5 or controller.type=qp"
_BARE_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_\-]*")


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def expand_field(data: dict[str, Any], field: str, path: str | Path) -> list[str]:
    """The concrete fields of ``field``, whose list positions may be ``*`` (every entry):
    ``robots.*.grasp.friction`` is every arm's pad friction, varied together.

    Raises:
        ScenarioError: a ``*`` stands where there is no list.
    """
    parts = field.split(".")
    if "*" not in parts:
        return [field]
    k = parts.index("*")
    node: Any = data
    for part in parts[:k]:
        if isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        elif isinstance(node, dict) and part in node:
            node = node[part]
        else:
            return [field]  # the walk names what is missing
    if not isinstance(node, list):
        raise ScenarioError(
            path, ".".join(parts[: k + 1]), "'*' stands for every entry of a list; this is not one."
        )
    out: list[str] = []
    for i in range(len(node)):
        out += expand_field(data, ".".join([*parts[:k], str(i), *parts[k + 1 :]]), path)
    return out


def with_perturbation_default(data: dict[str, Any], field: str) -> dict[str, Any]:
    """The task, with a numeric ``perturbations.NAME`` field it leaves out set to its default
    (zero: the model off), so that any task's perturbations can be swept from the ideal run;
    the task itself otherwise (not copied)."""
    parts = field.split(".")
    if len(parts) != 2 or parts[0] != "perturbations":
        return data
    table = data.get("perturbations", {})
    if not isinstance(table, dict) or parts[1] in table:
        return data
    defaults = {
        f.name: f.default
        for f in dataclasses.fields(Perturbations)
        if isinstance(f.default, int | float) and not isinstance(f.default, bool)
    }
    if parts[1] not in defaults:
        return data
    return {**data, "perturbations": {**table, parts[1]: defaults[parts[1]]}}


def _list_index(node: list[Any], part: str, parts: list[str], k: int, path: str | Path) -> int:
    """The index ``part`` of the list ``node`` (the ``k``-th part of the field), checked."""
    here = ".".join(parts[: k + 1])
    if not part.isdigit():
        raise ScenarioError(
            path,
            here,
            f"is a list position: give an index from 0 to {len(node) - 1}, or * for every entry.",
        )
    index = int(part)
    if index >= len(node):
        raise ScenarioError(
            path,
            here,
            f"index {index} is out of range: {'.'.join(parts[:k]) or 'the list'} has "
            f"{len(node)} entries (0 to {len(node) - 1}).",
        )
    return index


def _check_parts(field: str, path: str | Path, what: str) -> list[str]:
    parts = field.split(".")
    if not field or not all(parts):
        raise ScenarioError(path, field, f"no such field to {what} in this task.")
    return parts


def check_field(data: dict[str, Any], field: str, path: str | Path) -> None:
    """Raise unless ``field`` (dotted; ``*`` for every entry of a list) names numbers of the
    task (what ``sweep`` and ``stress --vary`` can vary; a numeric ``perturbations.NAME`` the
    task leaves out counts, at its default).

    Raises:
        ScenarioError: the field does not exist, an index is out of range, or it names a
            table, a list or a string; the message names the field and what is there.
    """
    data = with_perturbation_default(data, field)
    concrete = expand_field(data, field, path)
    if concrete != [field]:
        for one in concrete:
            check_field(data, one, path)
        return
    node: Any = data
    parts = _check_parts(field, path, "sweep")
    for k, part in enumerate(parts):
        if isinstance(node, list):
            node = node[_list_index(node, part, parts, k, path)]
        elif isinstance(node, dict):
            if part not in node:
                raise ScenarioError(
                    path,
                    ".".join(parts[: k + 1]),
                    "no such field to sweep in this task."
                    + (f" Here: {', '.join(sorted(node))}." if node else ""),
                )
            node = node[part]
        else:
            raise ScenarioError(
                path, ".".join(parts[: k + 1]), "no such field to sweep in this task."
            )
    if not _is_number(node):
        shown = (
            "a table"
            if isinstance(node, dict)
            else "a list"
            if isinstance(node, list)
            else repr(node)
        )
        raise ScenarioError(
            path, field, f"is {shown}, not a number; only a numeric field can be varied."
        )


def set_number(data: dict[str, Any], field: str, value: float, path: str | Path) -> dict[str, Any]:
    """A copy of a parsed task with the number at ``field`` (dotted, e.g. ``object.mass``,
    ``robots.0.base.xyz.2``, or ``robots.*.grasp.friction`` for every arm) set to ``value``;
    an integer field stays an integer when the value is whole.

    Raises:
        ScenarioError: ``field`` is not a number of the task (:func:`check_field`).
    """
    data = with_perturbation_default(data, field)
    check_field(data, field, path)
    out = copy.deepcopy(data)
    for one in expand_field(data, field, path):
        node: Any = out
        parts = one.split(".")
        for part in parts[:-1]:
            node = node[int(part)] if isinstance(node, list) else node[part]
        last: Any = int(parts[-1]) if isinstance(node, list) else parts[-1]
        old = node[last]
        node[last] = int(value) if isinstance(old, int) and float(value).is_integer() else value
    return out


def _set_one(out: dict[str, Any], field: str, value: Any, path: str | Path) -> None:
    """Set ``value`` at the concrete ``field`` of ``out`` in place; a missing key of a table
    (and missing tables on the way) is created, so that an unset field can be given; the
    task-file reader then refuses a key that is not a field, naming the allowed ones."""
    parts = _check_parts(field, path, "set")
    node: Any = out
    for k, part in enumerate(parts):
        last = k == len(parts) - 1
        if isinstance(node, list):
            index = _list_index(node, part, parts, k, path)
            if last:
                node[index] = value
            else:
                node = node[index]
        elif isinstance(node, dict):
            if last:
                node[part] = value
            else:
                node = node.setdefault(part, {})
        else:
            raise ScenarioError(
                path,
                ".".join(parts[:k]),
                f"is {node!r}, not a table or a list: '{field}' cannot be set.",
            )


def apply_overrides(
    data: dict[str, Any], overrides: Mapping[str, Any], path: str | Path
) -> dict[str, Any]:
    """A copy of a parsed task with each ``field: value`` of ``overrides`` set, in order.

    Args:
        data: the parsed TOML of a task file (not modified).
        overrides: dotted fields (``*`` for every entry of a list) and the values to put
            there, as TOML would give them (numbers, strings, booleans, lists, tables).
        path: the task file, for messages.

    Raises:
        ScenarioError: a field walks through a number or a string, or an index is out of
            range. A value the field does not accept is refused later, by the reader.
    """
    out = copy.deepcopy(data)
    try:
        for field, value in overrides.items():
            for one in expand_field(out, field, path):
                _set_one(out, one, copy.deepcopy(value), path)
    except ScenarioError as exc:
        raise with_overrides_named(exc, overrides) from exc
    return out


def with_overrides_named(exc: ScenarioError, overrides: Mapping[str, Any]) -> ScenarioError:
    """The same error, its message ending with the overrides that were applied."""
    return ScenarioError(
        exc.path, exc.field, f"{exc.problem} (with the overrides {describe_overrides(overrides)})"
    )


def parse_value(text: str) -> Any:
    """A value as TOML reads it (``3.5``, ``true``, ``"qp"``, ``[0.3, 0.2, 0.2]``,
    ``{xyz = [0, 0, 0.1]}``); a bare word that is not TOML (``qp``) is that string.

    Raises:
        ValueError: neither TOML nor a bare word; the message is TOML's.
    """
    try:
        return tomllib.loads(f"value = {text}")["value"]
    except tomllib.TOMLDecodeError as exc:
        if _BARE_WORD.fullmatch(text.strip()):
            return text.strip()
        raise ValueError(str(exc)) from None


def parse_assignment(text: str, option: str = "--set") -> tuple[str, Any]:
    """``FIELD=VALUE`` -> (field, value), the value parsed by :func:`parse_value`.

    Raises:
        OptionError: no ``=``, an empty field, or a value that is not TOML.
    """
    field, sep, value = text.partition("=")
    field = field.strip()
    if not sep or not field:
        raise OptionError(option, f"{text!r}: {SET_EXAMPLE}.")
    if not value.strip():
        raise OptionError(option, f"{text!r}: the value is empty; {SET_EXAMPLE}.")
    try:
        return field, parse_value(value)
    except ValueError as exc:
        raise OptionError(
            option,
            f"{text!r}: the value is not TOML ({exc}); give a number, true or false, a word or "
            f"a quoted string, or a list like [0.3, 0.2, 0.2].",
        ) from None


def parse_assignments(texts: Iterable[str] | None, option: str = "--set") -> dict[str, Any]:
    """Every ``FIELD=VALUE`` of a repeated option, in order (a later one for the same field
    wins)."""
    out: dict[str, Any] = {}
    for text in texts or ():
        field, value = parse_assignment(text, option)
        out.pop(field, None)
        out[field] = value
    return out


def describe_overrides(overrides: Mapping[str, Any]) -> str:
    """``object.mass = 3.5, controller.type = "qp"`` for messages and provenance."""
    return ", ".join(f"{k} = {json.dumps(v, default=str)}" for k, v in overrides.items())
