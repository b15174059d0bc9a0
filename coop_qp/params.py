"""Typed, checked parameter tables: a frozen dataclass read from a TOML table.

Each field of a parameter dataclass declares its unit, its constraints and a one-line
help with :func:`param`; :func:`from_table` reads a table into it and raises
:class:`~coop_qp.exceptions.ScenarioError` naming the file, the field, the bad value and
what is allowed. Unknown keys are errors (a typo must not be silently ignored).
"""

from __future__ import annotations

import dataclasses
import difflib
import enum
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from coop_qp.exceptions import ScenarioError

T = TypeVar("T")


def param(
    default: Any,
    *,
    unit: str = "",
    help: str = "",
    positive: bool = False,
    nonnegative: bool = False,
    length: int | None = None,
) -> Any:
    """A parameter field with its unit, help text and constraints."""
    meta = {
        "unit": unit,
        "help": help,
        "positive": positive,
        "nonnegative": nonnegative,
        "length": length,
    }
    if isinstance(default, list | dict | np.ndarray):
        return dataclasses.field(default_factory=lambda: default, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _fail(path: str | Path, key: str, problem: str) -> ScenarioError:
    return ScenarioError(path, key, problem)


def unknown_keys(
    path: str | Path, prefix: str, given: typing.Iterable[str], allowed: typing.Iterable[str]
) -> None:
    """Raise for the first key of ``given`` that is not in ``allowed``, with a suggestion."""
    allowed = sorted(allowed)
    for key in given:
        if key not in allowed:
            close = difflib.get_close_matches(key, allowed, n=1)
            hint = f" Did you mean {close[0]!r}?" if close else ""
            raise _fail(
                path, f"{prefix}{key}", f"unknown field.{hint} Allowed here: {', '.join(allowed)}."
            )


def _kind(tp: Any) -> tuple[Any, bool]:
    """(base type, optional) of an annotation."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return (args[0] if len(args) == 1 else tp), True
    return tp, False


def convert(path: str | Path, key: str, value: Any, tp: Any, meta: dict[str, Any]) -> Any:
    """Check and convert one TOML value to the annotated type."""
    base, optional = _kind(tp)
    if value is None and optional:
        return None
    unit = f" [{meta.get('unit')}]" if meta.get("unit") else ""
    if isinstance(base, type) and issubclass(base, enum.Enum):
        allowed = [m.value for m in base]
        if value not in allowed:
            raise _fail(path, key, f"got {value!r}; allowed: {', '.join(map(repr, allowed))}.")
        return base(value)
    if base is bool:
        if not isinstance(value, bool):
            raise _fail(path, key, f"must be true or false, got {value!r}.")
        return value
    if base in (float, int):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise _fail(path, key, f"must be a number{unit}, got {value!r}.")
        if base is int and not isinstance(value, int):
            raise _fail(path, key, f"must be an integer, got {value!r}.")
        if not np.isfinite(value):
            raise _fail(path, key, f"must be finite, got {value!r}.")
        if meta.get("positive") and value <= 0:
            raise _fail(path, key, f"must be positive{unit}, got {value!r}.")
        if meta.get("nonnegative") and value < 0:
            raise _fail(path, key, f"must be zero or positive{unit}, got {value!r}.")
        return base(value)
    if base is str:
        if not isinstance(value, str):
            raise _fail(path, key, f"must be a string, got {value!r}.")
        return value
    if base is np.ndarray or typing.get_origin(base) is tuple:
        arr = value
        if not isinstance(arr, list) or not all(
            isinstance(x, int | float) and not isinstance(x, bool)
            for x in np.ravel(np.array(arr, dtype=object))
        ):
            raise _fail(path, key, f"must be a list of numbers{unit}, got {value!r}.")
        out = np.array(arr, dtype=float)
        n = meta.get("length")
        if n is not None and out.shape != (n,):
            raise _fail(path, key, f"must be a list of {n} numbers{unit}, got {value!r}.")
        if not np.all(np.isfinite(out)):
            raise _fail(path, key, f"must be finite, got {value!r}.")
        if meta.get("positive") and np.any(out <= 0):
            raise _fail(path, key, f"must be positive{unit}, got {value!r}.")
        if meta.get("nonnegative") and np.any(out < 0):
            raise _fail(path, key, f"must be zero or positive{unit}, got {value!r}.")
        return out
    raise TypeError(f"unsupported parameter type {tp!r} for {key}")


def from_table(cls: type[T], table: dict[str, Any], path: str | Path, prefix: str = "") -> T:
    """Build the parameter dataclass ``cls`` from a TOML table, checking every key."""
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown_keys(path, prefix, table, fields)
    hints = typing.get_type_hints(cls)
    kwargs = {
        name: convert(
            path, f"{prefix}{name}", table[name], hints[name], dict(fields[name].metadata)
        )
        for name in table
    }
    try:
        return cls(**kwargs)
    except ValueError as exc:
        raise _fail(path, prefix.rstrip("."), str(exc)) from exc


def describe(cls: type) -> list[tuple[str, str, str, str]]:
    """(name, default, unit, help) of every parameter, for docs and ``--help``."""
    rows = []
    for f in dataclasses.fields(cls):
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc,operator]
        shown = repr(default.value) if isinstance(default, enum.Enum) else repr(default)
        rows.append((f.name, shown, f.metadata.get("unit", ""), f.metadata.get("help", "")))
    return rows
