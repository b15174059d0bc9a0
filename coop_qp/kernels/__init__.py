"""Compiled kernels of the hot paths (numba), and the switch that turns them off.

The kernels are plain functions over preallocated float64 arrays; :func:`jit` compiles them
with ``numba.njit(cache=True)`` when numba is installed and ``COOP_QP_NO_JIT`` is unset
(or ``0``). Without numba, or with ``COOP_QP_NO_JIT=1``, :data:`JIT` is False: the
functions stay plain Python (correct but slow) and every fast path declines, so the
controllers run their readable reference code. Why numba and not a C++ extension:
``docs/performance.md``.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

_DISABLED = os.environ.get("COOP_QP_NO_JIT", "0") not in ("", "0")

_numba: Any = None
if not _DISABLED:
    try:
        import numba as _numba
    except ImportError:  # pragma: no cover - depends on the environment
        _numba = None

JIT: bool = _numba is not None
"""True when the kernels are compiled (numba present and not disabled)."""

_KERNELS: list[Any] = []  # every compiled dispatcher, for :func:`cache_is_warm`


def jit(fn: F) -> F:
    """``numba.njit(cache=True)`` of ``fn`` when :data:`JIT`, else ``fn`` itself.

    The plain function stays reachable as ``fn.py_func`` either way (tests run both)."""
    if _numba is None:
        fn.py_func = fn  # type: ignore[attr-defined]
        return fn
    dispatcher = _numba.njit(cache=True)(fn)
    _KERNELS.append(dispatcher)
    return dispatcher  # type: ignore[no-any-return]


def cache_is_warm() -> bool:
    """False when some kernel imported so far has no on-disk cache yet (the first run on a
    machine compiles it, ~20-60 s); True without numba or when every one is cached.

    A cache made stale by an edited kernel is not detected: numba recompiles it silently.
    """
    for dispatcher in _KERNELS:
        path = getattr(getattr(getattr(dispatcher, "_cache", None), "_cache_file", None),
                       "_index_path", None)  # fmt: skip
        if path is not None and not os.path.exists(path):
            return False
    return True
