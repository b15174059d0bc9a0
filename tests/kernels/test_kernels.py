"""The ``jit`` decorator: the registry of kernels, the reason when they are not compiled, and
processes that take turns compiling a kernel instead of compiling it twice."""

from __future__ import annotations

import fcntl
import importlib
import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

import coop_qp.kernels as kernels
from coop_qp.kernels import JIT, KERNELS, NOT_COMPILED, compiled_signatures, kernel_name

TINY = textwrap.dedent(
    """
    from coop_qp.kernels import jit

    @jit
    def total(x):
        s = 0.0
        for v in x:
            s += v
        return s
    """
)

CHILD = textwrap.dedent(
    """
    import json, sys, time
    import numpy as np
    from numba.core import event

    compiled = []

    class Listener(event.Listener):
        def on_start(self, ev):
            pass

        def on_end(self, ev):
            compiled.append(ev.data["dispatcher"].py_func.__name__)

    event.register("numba:compile", Listener())
    import tiny

    print("ready", flush=True)
    start = time.perf_counter()
    value = tiny.total(np.ones(3))
    print(json.dumps({"value": value, "s": time.perf_counter() - start, "compiled": compiled}))
    """
)


def test_every_decorated_kernel_is_listed_with_its_name():
    """KERNELS holds the shipped kernels by module and function, and the compiled or
    interpreted functions themselves (their py_func is the plain one)."""
    importlib.import_module("coop_qp.kernels.kkt")
    names = {kernel_name(k) for k in KERNELS}
    assert "coop_qp.kernels.kkt.kkt" in names
    assert all(callable(k) and callable(k.py_func) for k in KERNELS)
    assert set(compiled_signatures()) == names
    assert (NOT_COMPILED is None) is JIT


def test_the_reason_names_the_switch_or_the_missing_package():
    """Without numba, or with COOP_QP_NO_JIT=1, NOT_COMPILED says which, in plain words."""
    res = subprocess.run(
        [sys.executable, "-c", "import coop_qp.kernels as k; print(k.JIT, k.NOT_COMPILED)"],
        capture_output=True,
        text=True,
        env={**os.environ, "COOP_QP_NO_JIT": "1"},
        check=True,
    )
    assert res.stdout.strip() == "False COOP_QP_NO_JIT=1 is set"


@pytest.mark.skipif(not JIT, reason="the turns are numba's compilations")
def test_a_process_that_finds_a_kernel_being_compiled_waits_and_loads_it(tmp_path: Path):
    """While one process compiles a kernel (it holds the kernel's turn), another that needs
    it waits, then loads it from the cache: it compiles nothing itself."""
    (tmp_path / "tiny.py").write_text(TINY)
    sys.path.insert(0, str(tmp_path))
    try:
        tiny = importlib.import_module("tiny")
    finally:
        sys.path.remove(str(tmp_path))
    cache = tiny.total._cache
    lock = Path(cache.cache_path) / f"{cache._impl.filename_base}.lock"
    lock.parent.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), *sys.path])}
    with open(lock, "a") as held:
        fcntl.flock(held, fcntl.LOCK_EX)  # this process's turn
        child = subprocess.Popen(
            [sys.executable, "-c", CHILD], stdout=subprocess.PIPE, text=True, env=env
        )
        assert child.stdout is not None
        assert child.stdout.readline().strip() == "ready"
        time.sleep(1.0)  # the child is at its first call, waiting for its turn
        kernels._local.compiling = True  # compile in this turn (the lock is ours)
        try:
            assert tiny.total(np.arange(4.0)) == 6.0
        finally:
            kernels._local.compiling = False
    out, _ = child.communicate(timeout=120)
    report = json.loads(out)
    assert report["value"] == 3.0 and report["compiled"] == []
    assert report["s"] >= 0.9  # it waited for the turn rather than compiling at once
