"""Bounds on every size a user gives, checked before anything is allocated.

A tolerance, a grid, a number of workers, states or values, the length of a time vector,
the shape an array claims in a file: each is checked here against a stated ceiling, so a
typo (``1e9``) is a message naming the option and its range, not a ``MemoryError``, a
swapping machine or a search that never ends.
"""

from __future__ import annotations

import math

from coop_qp.exceptions import OptionError

MAX_VALUES = 100_000  # points of a sweep or a stress grid
MAX_STATES = 10_000  # random states of ``coop-qp robots --check``
MAX_TICKS = 1_000_000  # ticks of a run (and of a run log)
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
