"""Where runs execute: this process, a pool of worker processes, or a Dask cluster.

All three are a :class:`concurrent.futures.Executor` (Dask's through
``Client.get_executor``), so sweeps and stress searches have one code path and no scheduler
of their own: :class:`Dispatcher` submits plain :class:`~coop_qp.studies.sweep.RunSpec` data, serves
the runs a store already holds without running them, and appends every finished run to the
store as soon as it arrives. Why Dask rather than Ray: ``docs/stress.md``.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing
import multiprocessing.context
import os
import sys
import threading
from collections.abc import Callable, Iterator
from typing import Any

from coop_qp.exceptions import OptionalDependencyError, OptionError
from coop_qp.studies.store import RunStore

CLUSTER_EXTRA = 'pip install "coop_qp[cluster]"'

CLUSTER_TIMEOUT = 10.0  # [s] to connect to a Dask scheduler


_MAIN_LOCK = threading.Lock()


@contextlib.contextmanager
def _main_hidden() -> Iterator[None]:
    """While a worker is being started, ``__main__`` looks like an interactive session
    (no ``__spec__``, no ``__file__``), so multiprocessing does not tell the worker to
    import it: a script without an ``if __name__ == "__main__":`` guard would run again in
    every worker and fail there ("bootstrapping phase", then ``BrokenProcessPool``)."""
    main = sys.modules.get("__main__")
    if main is None:
        yield
        return
    missing = object()
    with _MAIN_LOCK:
        spec = getattr(main, "__spec__", None)
        file = main.__dict__.get("__file__", missing)
        main.__spec__ = None
        if file is not missing:
            del main.__file__
        try:
            yield
        finally:
            main.__spec__ = spec
            if file is not missing:
                main.__file__ = file  # type: ignore[assignment]


class _NoMainSpawnProcess(multiprocessing.context.SpawnProcess):
    """A spawned worker process that does not import the parent's ``__main__``.

    The runs it executes are functions of coop_qp (or of another importable module) on
    plain data, so the parent's script is not needed there; this is what lets the Python API
    run from a plain script, ``python -c`` and a notebook alike.
    """

    @staticmethod
    def _Popen(process_obj: Any) -> Any:  # noqa: N802 - multiprocessing's name
        with _main_hidden():
            return multiprocessing.context.SpawnProcess._Popen(process_obj)  # type: ignore[attr-defined]


class _NoMainSpawnContext(multiprocessing.context.SpawnContext):
    """The spawn start method with :class:`_NoMainSpawnProcess` workers."""

    Process = _NoMainSpawnProcess  # type: ignore[assignment]


_NO_MAIN_SPAWN = _NoMainSpawnContext()


class SerialExecutor(cf.Executor):
    """Runs each call at submission, in this process (``--workers 1``: easy to debug)."""

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> cf.Future[Any]:
        future: cf.Future[Any] = cf.Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except Exception as exc:  # a KeyboardInterrupt stops the sweep instead
            future.set_exception(exc)
        return future


def import_pandas() -> Any:
    """pandas, for ``to_frame()`` (imported only when asked for)."""
    try:
        import pandas
    except ImportError as exc:
        raise OptionalDependencyError(
            'to_frame() needs pandas: pip install "coop_qp[frames]"'
        ) from exc
    return pandas


def default_workers() -> int:
    """Every core this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


@contextlib.contextmanager
def open_executor(
    workers: int | None = None, cluster: str | None = None
) -> Iterator[tuple[cf.Executor, int]]:
    """An executor and how many runs it executes at once.

    Args:
        workers: worker processes (1: this process; None: every core). Ignored with ``cluster``.
        cluster: the address of a running Dask scheduler (``tcp://host:8786``); its workers
            must have coop_qp installed.

    Raises:
        OptionalDependencyError: ``cluster`` is given but Dask distributed is not installed.
        OptionError: no scheduler answers at ``cluster``.
    """
    if cluster:
        try:
            from distributed import Client
        except ImportError as exc:
            raise OptionalDependencyError(
                f"--cluster needs Dask distributed: {CLUSTER_EXTRA}"
            ) from exc
        try:
            client = Client(cluster, timeout=CLUSTER_TIMEOUT)
        except (OSError, TimeoutError, ValueError) as exc:
            raise OptionError(
                "--cluster",
                f"cannot reach a Dask scheduler at {cluster!r} within {CLUSTER_TIMEOUT:g} s "
                f"({exc}). Start one ('dask scheduler', then 'dask worker ADDRESS' on each "
                f"machine) and give its address, e.g. tcp://host:8786.",
            ) from exc
        try:
            capacity = max(1, sum(client.nthreads().values()))
            yield client.get_executor(pure=False), capacity
        finally:
            client.close()
        return
    n = default_workers() if workers is None else workers
    if n < 1:
        raise ValueError(f"workers must be >= 1, got {n}")
    if n == 1:
        yield SerialExecutor(), 1
        return
    # spawn, not fork: a forked MuJoCo/OpenMP state is not safe, and the workers build
    # everything from plain data anyway. The workers do not re-import __main__ (_NoMainSpawn).
    pool = cf.ProcessPoolExecutor(n, mp_context=_NO_MAIN_SPAWN)
    try:
        yield pool, n
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


class Dispatcher:
    """Submits runs, serves the ones already stored, records the ones that finish.

    Attributes:
        new: runs executed and stored by this dispatcher.
        cached: runs served from the store.
    """

    def __init__(
        self,
        store: RunStore,
        executor: cf.Executor,
        fn: Callable[[Any], dict[str, Any]],
        progress: Any = None,
    ) -> None:
        module = getattr(fn, "__module__", None)
        if module == "__main__" and isinstance(executor, cf.ProcessPoolExecutor):
            raise OptionError(
                "run_fn",
                f"{getattr(fn, '__name__', fn)!r} is defined in the script (__main__), which the "
                f"worker processes do not import; define it in a module, or use workers=1.",
            )
        self.store = store
        self.executor = executor
        self.fn = fn
        self.progress = progress
        self.new = 0
        self.cached = 0
        self._known = store.records()
        self._pending: dict[cf.Future[dict[str, Any]], Any] = {}
        self._ready: list[tuple[Any, dict[str, Any]]] = []

    def submit(self, spec: Any) -> None:
        """Queue one run (a :class:`~coop_qp.studies.sweep.RunSpec`)."""
        record = self._known.get(spec.key)
        if record is not None:
            self.cached += 1
            self._ready.append((spec, record))
            self._tick()
            return
        future = self.executor.submit(self.fn, spec)
        self._pending[future] = spec
        if future.done():  # run at submission (SerialExecutor): store it now
            self._ready.append(self._finish(future))

    def next_done(self) -> list[tuple[Any, dict[str, Any]]]:
        """The runs that finished (waiting for at least one); [] when nothing is queued."""
        if not self._ready and self._pending:
            done, _ = cf.wait(self._pending, return_when=cf.FIRST_COMPLETED)
            self._ready += [self._finish(f) for f in done]
        out, self._ready = self._ready, []
        return out

    def _finish(self, future: cf.Future[dict[str, Any]]) -> tuple[Any, dict[str, Any]]:
        """Store a finished run as soon as it is known."""
        spec = self._pending.pop(future)
        record = future.result()
        self.store.append(record)
        self._known[spec.key] = record
        self.new += 1
        self._tick()
        return spec, record

    def _tick(self) -> None:
        if self.progress is not None:
            self.progress.update(1)
