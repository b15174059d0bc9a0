"""Bounds on every size a user gives, checked before anything is allocated.

A tolerance, a grid, a number of workers, states or values, the length of a time vector,
the shape an array claims in a file: each is checked here against a stated ceiling, so a
typo (``1e9``) is a message naming the option and its range, not a ``MemoryError``, a
swapping machine or a search that never ends.
"""

from __future__ import annotations

import math

from coop_qp.exceptions import OptionError

MAX_VALUES = 100_000  # points of a sweep or a stress grid; runs of a campaign
MAX_TRIALS = 100_000  # trials per strategy of a campaign
MAX_STATES = 10_000  # random states of ``coop-qp robots --check``
MAX_TICKS = 1_000_000  # ticks of a run (the log is pre-allocated, about 1 kB a tick)
MAX_TICK_S = 1.0  # [s] longest mean step of a run log's times (a replay has 30 frames a second)
MAX_ARRAY_ELEMENTS = 200_000_000  # elements one array of a file may claim (1.6 GB of floats)
WORKERS_PER_CORE = 4  # worker processes per usable core at most


def check_count(what: str, value: object, low: int, high: int, fix: str = "") -> int:
    """``value`` as an int in ``[low, high]``, or an :class:`OptionError` naming ``what``.

    Args:
        what: the option or argument, for the message (``"--grid"``).
        value: what was given (an int, or a float that is a whole number).
        low, high: the accepted range, ends included.
        fix: a sentence on what to do instead, appended to the message.

    Raises:
        OptionError: not a whole number, or out of range.
    """
    tail = f" {fix}" if fix else ""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise OptionError(what, f"must be a whole number from {low} to {high}, got {value!r}.")
    if isinstance(value, float) and not (math.isfinite(value) and value.is_integer()):
        raise OptionError(what, f"must be a whole number from {low} to {high}, got {value!r}.")
    n = int(value)
    if not low <= n <= high:
        raise OptionError(what, f"must be from {low} to {high}, got {n}.{tail}")
    return n


def array_too_large(shape: tuple[int, ...]) -> str | None:
    """Why an array of ``shape`` may not be read (more than :data:`MAX_ARRAY_ELEMENTS`
    elements: a file's header can claim any size), or None when it may."""
    n = math.prod(int(d) for d in shape)
    if n > MAX_ARRAY_ELEMENTS:
        return (
            f"claims an array of shape {shape} ({n:.3g} elements), more than the "
            f"{MAX_ARRAY_ELEMENTS:.0e} a file of coop_qp may hold"
        )
    return None


MAX_TOML_DEPTH = 32  # nesting of tables and arrays in a task or robot file
MAX_TOML_BYTES = 10_000_000  # size of a task or robot file
_INT_LIMIT = 2**63  # integers beyond a 64-bit integer are typos (and overflow NumPy)


def read_toml(text: str) -> dict[str, object]:
    """Parse a task or robot file's TOML, with bounds on what it may hold.

    Raises:
        tomllib.TOMLDecodeError: the text is not TOML (the message says where).
        ValueError: the file is larger than :data:`MAX_TOML_BYTES`, nested deeper than
            :data:`MAX_TOML_DEPTH`, or holds an integer beyond 64 bits; the message names
            the field.
    """
    import tomllib

    if len(text) > MAX_TOML_BYTES:
        raise ValueError(f"is {len(text):,} characters long, more than {MAX_TOML_BYTES:,}.")
    try:
        data = tomllib.loads(text)
    except RecursionError:
        raise ValueError(
            f"nests arrays or tables too deeply (at most {MAX_TOML_DEPTH} levels)."
        ) from None
    _check_toml(data, "", 0)
    return data


def _check_toml(node: object, where: str, depth: int) -> None:
    if depth > MAX_TOML_DEPTH:
        raise ValueError(
            f"field '{where}' nests arrays or tables too deeply (at most {MAX_TOML_DEPTH} levels)."
        )
    if isinstance(node, dict):
        for k, v in node.items():
            _check_toml(v, f"{where}.{k}" if where else str(k), depth + 1)
    elif isinstance(node, list):
        for i, v in enumerate(node):
            _check_toml(v, f"{where}.{i}" if where else str(i), depth + 1)
    elif isinstance(node, int) and not isinstance(node, bool) and abs(node) >= _INT_LIMIT:
        digits = len(str(abs(node)))
        raise ValueError(
            f"field '{where}' is an integer of {digits} digits, beyond a 64-bit integer."
        )
