"""The QP allocator: same interface as alpha; shares F_o exactly, within the torque limits
and the internal-wrench bounds, where alpha exceeds a limit."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from qp_stubs import BrokenSolver

from coop_qp.allocators import AllocationProblem, AlphaAllocator
from coop_qp.allocators.qp import QPAllocator, QPAllocatorSettings, allocation_problem
from coop_qp.allocators.registry import make_allocator
from coop_qp.controllers.augmented_object import AugmentedObjectController
from coop_qp.models.grasp import split_wrenches
from coop_qp.models.team import TeamState
from coop_qp.qp.solver import Backend, make_solver
from coop_qp.scenario.assembly import assemble
from coop_qp.scenario.task_file import load_scenario
from coop_qp.spatial import wrench_shift

DATA = Path(__file__).parents[1] / "data" / "qp_states.npz"


def _split(v: np.ndarray, dofs: list[int]) -> tuple[np.ndarray, ...]:
    return tuple(np.split(v, np.cumsum(dofs)[:-1]))


@pytest.fixture(scope="module")
def heavy_problems() -> list[AllocationProblem]:
    """The augmented-object controller's allocation problems on the heavy task, at states
    recorded during the move (0.3 s to 1.9 s)."""
    task = assemble(load_scenario("heavy_two_panda"), "augmented_object")
    ctrl = task.controller
    assert isinstance(ctrl, AugmentedObjectController)
    dofs = task.team.dofs
    with np.load(DATA) as data:
        t, q, qd, q0 = (data[f"heavy_minimax/{k}"] for k in ("t", "q", "qd", "q0"))
    ctrl.reset(TeamState(_split(q0, dofs), _split(np.zeros_like(q0), dofs)))
    out = []
    for tk, qk, qdk in zip(t, q, qd, strict=True):
        cmd, _, _ = ctrl.object_command(float(tk), TeamState(_split(qk, dofs), _split(qdk, dofs)))
        out.append(cmd.problem)
    return out


def _torques(problem: AllocationProblem, wrenches: np.ndarray) -> list[np.ndarray]:
    return [
        J.T @ w + base
        for J, w, base in zip(problem.jacobians, wrenches, problem.base_torques, strict=True)
    ]


def _peak(problem: AllocationProblem, wrenches: np.ndarray) -> float:
    return max(
        float(np.max(np.abs(tau) / lim))
        for tau, lim in zip(_torques(problem, wrenches), problem.torque_limits, strict=True)
    )


def _internal(problem: AllocationProblem, wrenches: np.ndarray) -> np.ndarray:
    """Internal part of the grasp wrenches the allocation makes the hands apply (package
    decomposition): share minus own effector dynamics, moved to the grasp point."""
    pts = problem.grasp_points
    grasp = np.array(
        [
            wrench_shift(problem.point - p) @ (w - own)
            for p, w, own in zip(pts, wrenches, problem.own_wrenches, strict=True)
        ]
    )
    return split_wrenches(grasp, pts).internal


def test_registered_as_qp():
    """``allocator = "qp"`` is known to the registry once the QP module is loaded."""
    assert isinstance(make_allocator("qp"), QPAllocator)


def test_sums_to_f_o_within_limits_where_alpha_exceeds(heavy_problems):
    """Every allocation sums to F_o (1e-9), keeps every torque (gravity, null-space and
    passive terms included) within its limit and the internal wrench within its bounds;
    alpha exceeds a limit on some of the same problems."""
    qp, alpha = QPAllocator(), AlphaAllocator()
    bounds = QPAllocatorSettings()
    alpha_peak, qp_peak = 0.0, 0.0
    relaxed = failed = 0
    for p in heavy_problems:
        a = qp.allocate(p)
        relaxed += int(a.info["qp_relaxed"])
        failed += int(a.info["qp_failed"])
        assert a.alpha is None and a.wrenches.shape == (2, 6)
        np.testing.assert_allclose(a.wrenches.sum(axis=0), p.F_o, atol=1e-9 * np.abs(p.F_o).max())
        qp_peak = max(qp_peak, _peak(p, a.wrenches))
        alpha_peak = max(alpha_peak, _peak(p, alpha.allocate(p).wrenches))
        internal = _internal(p, a.wrenches)
        assert np.max(np.abs(internal[:, :3])) <= bounds.internal_force + 1e-6
        assert np.max(np.abs(internal[:, 3:])) <= bounds.internal_moment + 1e-6
    assert qp_peak <= 1.0
    assert alpha_peak > 1.1
    assert relaxed == failed == 0


def test_matches_an_independent_solver(heavy_problems):
    """ProxQP (persistent) and quadprog give the same allocation (1e-6 relative)."""
    settings = QPAllocatorSettings()
    prox, ref = make_solver(Backend.PROXQP), make_solver(Backend.QUADPROG)
    for p in heavy_problems[::10]:
        qp = allocation_problem(p, settings)
        a, b = prox.solve(qp), ref.solve(qp)
        assert a.found and b.found
        np.testing.assert_allclose(a.x, b.x, atol=1e-6 * np.abs(b.x).max())


def test_impossible_f_o_gives_way_not_the_limits(heavy_problems):
    """Ten times the object wrench cannot be produced: the sum (tracking) gives way, the
    torques stay within limits and the tick counts as relaxed."""
    p = heavy_problems[len(heavy_problems) // 2]
    big = dataclasses.replace(p, F_o=10.0 * p.F_o)
    qp = QPAllocator()
    a = qp.allocate(big)
    assert a.info["qp_relaxed"] == 1.0 and a.info["qp_failed"] == 0.0
    assert _peak(big, a.wrenches) <= 1.0 + 1e-6
    assert qp.solver._solvers  # the relaxation stages ran
    assert np.linalg.norm(a.wrenches.sum(axis=0) - big.F_o) > 0.1 * np.linalg.norm(big.F_o)


_Broken = BrokenSolver


def test_falls_back_to_alpha_when_nothing_solves(heavy_problems):
    """If no QP solves, the allocator returns alpha's allocation and counts a failure."""
    qp = QPAllocator()
    qp.solver.factory = _Broken
    p = heavy_problems[0]
    a = qp.allocate(p)
    np.testing.assert_allclose(a.wrenches, AlphaAllocator().allocate(p).wrenches)
    assert a.info["qp_failed"] == 1.0
