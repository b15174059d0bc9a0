"""Checks of the arguments of the public Python API, with the package's own errors.

``coop_qp.run(123)`` or ``Robot("panda", base="x")`` used to fail deep inside with a bare
``TypeError`` or ``AttributeError``; each public entry point checks the types of what it is
given here first, and raises an :class:`~coop_qp.exceptions.OptionError` (also a
``ValueError``) that names the argument, what was given and what is expected.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from coop_qp.exceptions import OptionError


def _shown(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def path_arg(value: Any, what: str) -> Path:
    """``value`` as a :class:`~pathlib.Path`: a non-empty ``str`` or path-like."""
    if isinstance(value, str | os.PathLike) and str(os.fspath(value)).strip():
        return Path(os.fspath(value))
    raise OptionError(what, f"must be a file name (a str or a Path), got {_shown(value)}.")


def name_arg(value: Any, what: str) -> str | None:
    """``value`` as a registry name: None (the default) or a non-empty ``str``."""
    if value is None or (isinstance(value, str) and value.strip()):
        return value
    raise OptionError(what, f"must be a name (a str) or None, got {_shown(value)}.")


def instance_arg(value: Any, types: type | tuple[type, ...], what: str, expected: str) -> Any:
    """``value`` itself if it is an instance of ``types`` (None allowed when it is one)."""
    if isinstance(value, types):
        return value
    raise OptionError(what, f"must be {expected}, got {_shown(value)}.")


def sequence_arg(value: Any, what: str, expected: str) -> list[Any]:
    """``value`` as a list: a list or tuple (not a str, a number or None)."""
    if isinstance(value, list | tuple):
        return list(value)
    raise OptionError(what, f"must be a list of {expected}, got {_shown(value)}.")


def numbers_arg(value: Any, what: str) -> list[float]:
    """``value`` as a list of finite numbers."""
    items = sequence_arg(value, what, "numbers")
    out = []
    for v in items:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise OptionError(what, f"must be a list of finite numbers, got {_shown(v)} in it.")
        out.append(float(v))
    if not out:
        raise OptionError(what, "is empty; give at least one value.")
    return out


def observers_arg(value: Any, what: str = "observers") -> Sequence[Any]:
    """``value`` as a sequence of run observers (objects with ``on_tick``)."""
    items = sequence_arg(value, what, "run observers")
    for obs in items:
        if not all(hasattr(obs, m) for m in ("on_start", "on_tick", "on_end")):
            raise OptionError(
                what,
                f"{_shown(obs)} is not a run observer (on_start, on_tick, on_end); see "
                f"coop_qp.simulation.observer.RunObserver.",
            )
    return items
