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


def jit(fn: F) -> F:
    """``numba.njit(cache=True)`` of ``fn`` when :data:`JIT`, else ``fn`` itself.

    The plain function stays reachable as ``fn.py_func`` either way (tests run both)."""
    if _numba is None:
        fn.py_func = fn  # type: ignore[attr-defined]
        return fn
    return _numba.njit(cache=True)(fn)  # type: ignore[no-any-return]
