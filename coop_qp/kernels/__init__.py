"""Compiled kernels of the hot paths (numba), and the switch that turns them off.

The kernels are plain functions over preallocated float64 arrays; :func:`jit` compiles them
with ``numba.njit(cache=True)`` when numba is installed and ``COOP_QP_NO_JIT`` is unset
(or ``0``). Without numba, or with ``COOP_QP_NO_JIT=1``, :data:`JIT` is False: the
functions stay plain Python (correct but slow) and every fast path declines, so the
controllers run their readable reference code (:data:`NOT_COMPILED` says why). Why numba
and not a C++ extension: ``docs/performance.md``.

Every function :func:`jit` decorated is listed in :data:`KERNELS` (whatever module it lives
in), so that what was compiled, and how long it took, can be reported without naming the
kernels (:func:`compiled_signatures`, ``coop-qp compile``).
"""

from __future__ import annotations

import os
import threading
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

NOT_COMPILED: str | None = (
    None
    if JIT
    else "COOP_QP_NO_JIT=1 is set"
    if _DISABLED
    else 'numba is not installed: pip install "coop_qp[jit]" compiles them'
)
"""Why the kernels are not compiled, in plain words (None when :data:`JIT`)."""

KERNELS: list[Any] = []
"""Every function :func:`jit` decorated, in import order: numba dispatchers when
:data:`JIT`, else the plain functions."""


def jit(fn: F) -> F:
    """``numba.njit(cache=True)`` of ``fn`` when :data:`JIT`, else ``fn`` itself.

    The plain function stays reachable as ``fn.py_func`` either way (tests run both); the
    result is recorded in :data:`KERNELS`."""
    if _numba is None:
        fn.py_func = fn  # type: ignore[attr-defined]
        KERNELS.append(fn)
        return fn
    compiled = _numba.njit(cache=True)(fn)
    _compile_one_process_at_a_time(compiled)
    KERNELS.append(compiled)
    return compiled  # type: ignore[no-any-return]


_local = threading.local()


def _compile_one_process_at_a_time(dispatcher: Any) -> None:
    """Make processes take turns compiling ``dispatcher``: the first to need a signature
    compiles it under a lock file beside numba's cache files; one that finds the lock held
    waits, then loads the compiled code from the cache instead of compiling it again (the
    workers of ``coop-qp compile``, a sweep or a campaign on a fresh cache). Callees compile
    under their caller's turn. Where there is no ``fcntl`` or no cache folder, nothing
    changes."""
    try:
        import fcntl

        cache = dispatcher._cache
        lock = os.path.join(cache.cache_path, cache._impl.filename_base)
    except (ImportError, AttributeError):  # pragma: no cover - other platforms or numba
        return
    compile_alone = dispatcher.compile

    def compile_in_turn(sig: Any) -> Any:
        if getattr(_local, "compiling", False):
            return compile_alone(sig)
        try:
            os.makedirs(os.path.dirname(lock), exist_ok=True)
            handle = open(f"{lock}.lock", "a")  # noqa: SIM115 - held across the compile
        except OSError:
            return compile_alone(sig)
        _local.compiling = True
        try:
            fcntl.flock(handle, fcntl.LOCK_EX)
            return compile_alone(sig)
        finally:
            _local.compiling = False
            handle.close()  # releases the lock

    dispatcher.compile = compile_in_turn


def kernel_name(kernel: Any) -> str:
    """``module.function`` of a kernel of :data:`KERNELS`."""
    fn = getattr(kernel, "py_func", kernel)
    return f"{fn.__module__}.{fn.__qualname__}"


def compiled_signatures() -> dict[str, int]:
    """Per kernel of :data:`KERNELS` imported so far, the number of signatures compiled or
    loaded from the cache in this process (0: not used yet; all 0 without :data:`JIT`)."""
    return {kernel_name(k): len(getattr(k, "signatures", ())) for k in KERNELS}
