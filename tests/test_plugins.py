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
from coop_qp.allocators.allocator import CompiledSplit, SplitInput, run_split
from coop_qp.kernels import jit


@jit
def leader_split(problem, options, wrenches, alpha):
    """The first arm produces F_o, the others only their own effector dynamics."""
    problem = SplitInput(*problem)
    wrenches[:] = problem.own
    rest = problem.F_o.copy()
    for i in range(wrenches.shape[0]):
        rest -= problem.own[i]
    wrenches[0] += rest
    return 0


class LeaderAllocator(Allocator):
    """The first arm produces F_o, the others only their own effector dynamics."""

    name = "leader"

    def compiled_split(self) -> CompiledSplit:
        return CompiledSplit(leader_split, np.zeros(0))

    def allocate(self, problem: AllocationProblem) -> Allocation:
        return run_split(self.compiled_split(), problem)[1]


class RaisingAllocator(Allocator):
    """A bug in third-party code: it raises."""

    name = "raising"

    def allocate(self, problem: AllocationProblem) -> Allocation:
        raise ValueError("my bug")


class WrongShapeAllocator(Allocator):
    """Returns one wrench too many."""

    name = "wrong_shape"

    def allocate(self, problem: AllocationProblem) -> Allocation:
        return Allocation(wrenches=np.zeros((len(problem.own_wrenches) + 1, 6)))


class ExitingAllocator(Allocator):
    """Calls sys.exit in the middle of a run."""

    name = "exiting"

    def allocate(self, problem: AllocationProblem) -> Allocation:
        import sys

        sys.exit(0)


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


FAST_PLUGIN = """
import dataclasses, json
import numpy as np
from coop_qp.controllers.augmented_object import FastAugmented
from coop_qp.kernels import JIT
from coop_qp.models.team import TeamState
from coop_qp.scenario.assembly import assemble
from coop_qp.scenario.task_file import load_scenario

sc = load_scenario("two_panda_box")
sc = dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, allocator="leader"))
ctrl = assemble(sc).controller
path, refusal = ctrl.fast_path, ctrl.fast_path_refusal
if not JIT:  # the same blocks, interpreted
    ctrl.fast = FastAugmented(ctrl)
rng = np.random.default_rng(0)
arms = ctrl.team.arms
state = TeamState(tuple(a.home + rng.normal(0, 0.1, a.nv) for a in arms),
                  tuple(rng.normal(0, 0.3, a.nv) for a in arms))
fast = ctrl.compute(0.3, state)
fallbacks = ctrl.reference_ticks
block, ctrl.fast = ctrl.fast.split.split.__name__, None
ref = ctrl.compute(0.3, state)
print(json.dumps({"jit": JIT, "path": path, "refusal": refusal, "block": block,
                  "fallbacks": fallbacks,
                  "diff": max(float(np.max(np.abs(a - b))) for a, b in zip(fast.torques, ref.torques)),
                  "scale": max(float(np.max(np.abs(b))) for b in ref.torques)}))
"""


def test_a_plugin_allocator_that_declares_a_split_is_compiled(tmp_path):
    """The entry-point allocator declares its compiled split: the augmented-object
    controller's compiled tick covers it, runs the plugin's block (no fallback) and gives
    the readable code's torques to 1e-9."""
    env = _install(tmp_path, "[coop_qp.allocators]\nleader = my_split:LeaderAllocator\n")
    done = subprocess.run([sys.executable, "-c", FAST_PLUGIN], env=env, capture_output=True,
                          text=True, timeout=300)  # fmt: skip
    assert done.returncode == 0, done.stderr
    got = json.loads(done.stdout.splitlines()[-1])
    if got["jit"]:
        assert got["path"] == "augmented_object" and got["refusal"] is None
    assert got["block"] == "leader_split" and got["fallbacks"] == 0
    assert got["diff"] <= 1e-9 * max(1.0, got["scale"])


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


def test_a_failing_plugin_allocator_ends_its_run_not_the_others(tmp_path):
    """An allocator that raises, returns the wrong shape or calls sys.exit ends its own run
    with status controller_failed, saying what it did; the shipped allocator next to it
    runs, and the command exits 1 (a run failed), not 0 or 3."""
    env = _install(
        tmp_path,
        """[coop_qp.allocators]
        raising = my_split:RaisingAllocator
        wrong_shape = my_split:WrongShapeAllocator
        exiting = my_split:ExitingAllocator
        """,
    )
    out = tmp_path / "compare.json"
    done = _cli(env, "compare", "two_panda_box", "--controllers", "augmented_object",
                "--allocators", "raising,wrong_shape,exiting,equal", "--duration", "0.01",
                "-q", "--json", str(out))  # fmt: skip
    assert done.returncode == 1, done.stderr
    rows = {r["strategy"]: r for r in json.loads(out.read_text())}
    assert rows["equal"]["status"] == "ok"
    detail = {k: rows[k]["status_detail"] for k in ("raising", "wrong_shape", "exiting")}
    assert all(rows[k]["status"] == "controller_failed" for k in detail)
    assert "raised ValueError: my bug" in detail["raising"]
    assert "returned wrenches of shape (3, 6) (float64), expected (2, 6)" in detail["wrong_shape"]
    assert "called sys.exit(0)" in detail["exiting"]


def test_a_broken_plugin_leaves_version_and_help_working(tmp_path):
    """--version and --help work with a malformed entry point installed; --help says why
    the strategies cannot be listed."""
    env = _install(tmp_path, "[coop_qp.allocators]\nbroken = my_split:NOT_AN_ALLOCATOR\n")
    version = _cli(env, "--version")
    assert version.returncode == 0 and version.stdout.startswith("coop-qp ")
    helped = _cli(env, "--help")
    assert helped.returncode == 0
    assert "controllers and allocators: cannot be listed: the 'coop_qp.allocators'" in helped.stdout
