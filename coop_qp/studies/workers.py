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
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from coop_qp.bounds import WORKERS_PER_CORE, check_count
from coop_qp.exceptions import OptionalDependencyError, OptionError, WorkerLostError
from coop_qp.simulation.log_formats import import_pandas  # noqa: F401 - the studies' to_frame()
from coop_qp.studies.store import RunStore

CLUSTER_EXTRA = 'pip install "coop_qp[cluster]"'

CLUSTER_TIMEOUT = 10.0  # [s] to connect to a Dask scheduler
CLUSTER_WORKER_WAIT = 60.0  # [s] to wait for a scheduler's first worker
PARENT_POLL = 0.5  # [s] between a worker's checks that its parent is alive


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


def default_workers() -> int:
    """Every core this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def max_workers() -> int:
    """The most worker processes a study may start: :data:`WORKERS_PER_CORE` per core."""
    return WORKERS_PER_CORE * default_workers()


def check_workers(workers: object, what: str = "--workers") -> int:
    """``workers`` as a count from 1 to :func:`max_workers`.

    Raises:
        OptionError: not a whole number, below 1, or more processes than the cores can use
            (each worker holds its own MuJoCo and Pinocchio models).
    """
    return check_count(
        what,
        workers,
        1,
        max_workers(),
        f"Each worker is a process with its own models; this machine has "
        f"{default_workers()} usable cores. For more, use a cluster (--cluster).",
    )


def _watch_parent(parent: int) -> None:
    """End this worker when its parent is gone (killed with ``kill -9`` included)."""
    while True:
        time.sleep(PARENT_POLL)
        if os.getppid() != parent:
            os._exit(1)


def _worker_init(parent: int) -> None:
    """In each worker process: die with the parent, leave Ctrl-C to the parent (which ends
    the workers itself), so no worker outlives the command or prints a traceback."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):
            import ctypes

            pr_set_pdeathsig = 1
            ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, signal.SIGKILL)
    if os.getppid() != parent:  # the parent died before the worker started
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()


def _end_children(before: set[Any]) -> None:
    """Terminate the worker processes started since ``before`` (then kill the stubborn)."""
    children = [p for p in multiprocessing.active_children() if p not in before]
    for p in children:
        with contextlib.suppress(Exception):
            p.terminate()
    deadline = time.monotonic() + 2.0
    for p in children:
        p.join(max(0.0, deadline - time.monotonic()))
        if p.is_alive():
            with contextlib.suppress(Exception):
                p.kill()
                p.join(1.0)


def _cluster_capacity(client: Any, cluster: str) -> int:
    """Threads of the scheduler's workers; waits (and says so) while it has none."""
    nthreads = sum(client.nthreads().values())
    if nthreads:
        return int(nthreads)
    print(
        f"coop-qp: the Dask scheduler at {cluster} has no workers yet; waiting up to "
        f"{CLUSTER_WORKER_WAIT:g} s for one ('dask worker {cluster}' starts one).",
        file=sys.stderr,
        flush=True,
    )
    try:
        client.wait_for_workers(1, timeout=CLUSTER_WORKER_WAIT)
    except (TimeoutError, OSError) as exc:
        raise OptionError(
            "--cluster",
            f"the Dask scheduler at {cluster!r} has had no worker for "
            f"{CLUSTER_WORKER_WAIT:g} s. Start one with 'dask worker {cluster}'.",
        ) from exc
    return max(1, int(sum(client.nthreads().values())))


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
        except Exception as exc:  # noqa: BLE001 - any failure to connect (ucx://, tls://)
            raise OptionError(
                "--cluster",
                f"cannot reach a Dask scheduler at {cluster!r} within {CLUSTER_TIMEOUT:g} s "
                f"({exc}). Start one ('dask scheduler', then 'dask worker ADDRESS' on each "
                f"machine) and give its address, e.g. tcp://host:8786.",
            ) from exc
        try:
            yield client.get_executor(pure=False), _cluster_capacity(client, cluster)
        finally:
            with contextlib.suppress(Exception):  # a scheduler already gone
                client.close()
        return
    n = default_workers() if workers is None else check_workers(workers, "workers")
    if n == 1:
        yield SerialExecutor(), 1
        return
    # spawn, not fork: a forked MuJoCo/OpenMP state is not safe, and the workers build
    # everything from plain data anyway. The workers do not re-import __main__ (_NoMainSpawn).
    before = set(multiprocessing.active_children())
    pool = cf.ProcessPoolExecutor(
        n,
        mp_context=_NO_MAIN_SPAWN,
        initializer=_worker_init,
        initargs=(os.getpid(),),
    )
    try:
        yield pool, n
    except BaseException:
        # Interrupted (Ctrl-C, SIGTERM) or failed: the runs in flight are lost anyway, so
        # end the workers now rather than wait for them.
        _end_children(before)
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True, cancel_futures=True)


class Dispatcher:
    """Submits runs, serves the ones already stored, records the ones that finish.

    Attributes:
        new: runs executed and stored by this dispatcher.
        cached: runs served from the store.
        fresh: the records of the runs executed, in the order they finished.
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
        self.fresh: list[dict[str, Any]] = []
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
        record = _result(future)
        self.store.append(record)
        self._known[spec.key] = record
        self.fresh.append(record)
        self.new += 1
        self._tick()
        return spec, record

    def _tick(self) -> None:
        if self.progress is not None:
            self.progress.update(1)


def _result(future: cf.Future[dict[str, Any]]) -> dict[str, Any]:
    """A finished run's record; a dead worker or a lost scheduler is a
    :class:`WorkerLostError` (the finished runs are in the store: the same command resumes)."""
    try:
        return future.result()
    except BrokenProcessPool as exc:
        raise WorkerLostError(
            "a worker process died in the middle of a run (killed, or out of memory); the "
            "finished runs are in the store: run the same command to resume, with fewer "
            "--workers if memory is short."
        ) from exc
    except Exception as exc:
        if type(exc).__module__.split(".")[0] in {"distributed", "dask"} or isinstance(
            exc, OSError | TimeoutError | cf.CancelledError
        ):
            raise WorkerLostError(
                f"the Dask cluster lost a run ({type(exc).__name__}: {exc}); the finished runs "
                f"are in the store: run the same command to resume."
            ) from exc
        raise
