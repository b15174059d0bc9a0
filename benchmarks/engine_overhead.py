"""Per-task overhead of the engines ``coop-qp stress`` could send runs to, on this machine.

Each engine gets 2 worker processes and ``N`` tasks that do nothing but return a record the
size of a stress run's (a dict of ~40 floats); the figure is the wall time per task once the
engine is up, and the start-up time. A stress run costs seconds, so anything below a few
milliseconds per task is noise. Run: ``python benchmarks/engine_overhead.py [N]``; engines
that are not installed are skipped.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import sys
import time
from collections.abc import Callable
from typing import Any


def work(k: int) -> dict[str, float]:
    """What a worker returns for one run, without the run."""
    return {f"metric_{i}": float(k * i) for i in range(40)}


def _time(
    name: str,
    start: Callable[[], Any],
    submit_all: Callable[[Any, int], None],
    n: int,
    stop: Callable[[Any], None],
) -> None:
    t0 = time.perf_counter()
    engine = start()
    submit_all(engine, 8)  # warm the workers up
    t1 = time.perf_counter()
    submit_all(engine, n)
    t2 = time.perf_counter()
    stop(engine)
    print(f"{name:<28} start {t1 - t0:6.2f} s   {1e3 * (t2 - t1) / n:7.3f} ms/task  (n = {n})")


def _pool_all(pool: cf.Executor, n: int) -> None:
    list(cf.as_completed([pool.submit(work, k) for k in range(n)]))


def main(n: int) -> None:
    _time(
        "ProcessPoolExecutor(2)",
        lambda: cf.ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")),
        _pool_all,
        n,
        lambda p: p.shutdown(),
    )
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        print("dask distributed: not installed")
    else:

        def start_dask() -> Any:
            cluster = LocalCluster(
                n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
            )
            return cluster, Client(cluster)

        def dask_all(engine: Any, m: int) -> None:
            _pool_all(engine[1].get_executor(pure=False), m)

        _time(
            "dask distributed (2 procs)",
            start_dask,
            dask_all,
            n,
            lambda e: (e[1].close(), e[0].close()),
        )
    try:
        import ray
    except ImportError:
        print("ray: not installed")
    else:
        remote = ray.remote(work)

        def ray_all(_: Any, m: int) -> None:
            ray.get([remote.remote(k) for k in range(m)])

        _time(
            "ray (num_cpus=2)",
            lambda: ray.init(num_cpus=2, include_dashboard=False),
            ray_all,
            n,
            lambda _: ray.shutdown(),
        )


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 500)
