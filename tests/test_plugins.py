"""Third-party strategies through entry points, as a user's own installed package would add them.

The tests write a real distribution (a module and its ``.dist-info`` with ``entry_points.txt``)
into a temporary folder and put it on ``PYTHONPATH`` of a fresh process: exactly what
``pip install`` of a package with ``[project.entry-points."coop_qp.allocators"]`` leaves.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

PLUGIN = '''
"""A leader-follower split: the first arm takes the whole object wrench."""

import numpy as np

from coop_qp.allocators import Allocation, AllocationProblem, Allocator


class LeaderAllocator(Allocator):
    """The first arm produces F_o, the others only their own effector dynamics."""

    name = "leader"

    def allocate(self, problem: AllocationProblem) -> Allocation:
        wrenches = np.array(problem.own_wrenches, dtype=float)
        wrenches[0] += problem.F_o - wrenches.sum(axis=0)
        return Allocation(wrenches=wrenches)


NOT_AN_ALLOCATOR = 42
'''


def _install(tmp_path: Path, entry_points: str) -> dict[str, str]:
    (tmp_path / "my_split.py").write_text(PLUGIN)
    info = tmp_path / "my_split-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: my-split\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(textwrap.dedent(entry_points))
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(tmp_path), env.get("PYTHONPATH", "")])
    return env


def _cli(env: dict[str, str], *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "coop_qp.cli", *args],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.mark.slow
def test_entry_point_allocator_runs_from_the_command_line(tmp_path):
    """An allocator declared in another package's entry points is selectable by name and runs
    a MuJoCo closed loop whose object wrench the first arm carries (sum F_oi = F_o holds)."""
    env = _install(tmp_path, "[coop_qp.allocators]\nleader = my_split:LeaderAllocator\n")
    out = tmp_path / "leader.json"
    done = _cli(env, "run", "two_panda_box", "--allocator", "leader", "--duration", "0.3", "-q",
                "--json", str(out))  # fmt: skip
    assert done.returncode == 0, done.stderr
    metrics = json.loads(out.read_text())
    assert metrics["allocator"] == "leader" and metrics["status"] == "ok"
    assert metrics["position_error_max_m"] < 1e-3


def test_malformed_entry_point_is_named(tmp_path):
    """An entry point that is not an Allocator is reported with its package and target."""
    env = _install(tmp_path, "[coop_qp.allocators]\nbroken = my_split:NOT_AN_ALLOCATOR\n")
    done = _cli(env, "run", "two_panda_box", "--allocator", "broken", "--duration", "0.01", "-q")
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    assert (
        "the 'coop_qp.allocators' entry point 'broken' of my-split (my_split:NOT_AN_ALLOCATOR): "
        "points at 42; it must be an Allocator subclass (or an AllocatorEntry)." in done.stderr
    )
