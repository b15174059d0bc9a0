"""The QP allocator: same interface as alpha; shares F_o exactly, within the torque limits
and the internal-wrench bounds, where alpha exceeds a limit."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from allocation_problems import TASKS, internal_wrench, peak_ratio, random_problems
from qp_stubs import BrokenSolver

from coop_qp.allocators import AlphaAllocator, QPMinimaxAllocator
from coop_qp.allocators.qp import QPAllocator, QPAllocatorSettings, allocation_problem
from coop_qp.allocators.qp_minimax import minimax_problem
from coop_qp.allocators.registry import make_allocator
from coop_qp.qp.solver import Backend, make_solver
from coop_qp.scenario.assembly import assemble
from coop_qp.scenario.task_file import load_scenario

_peak = peak_ratio
_internal = internal_wrench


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


@pytest.mark.parametrize("task_name", TASKS)
@pytest.mark.parametrize("minimax", [False, True])
def test_weld_qp_equals_the_builder(request, rng, task_name, minimax):
    """On welds the preallocated QP (``WeldQP``) is the generic builder's QP exactly (every
    array, row block and variable) and it built every tick; on two Pandas, three arms and
    two UR5s, effort and minimax variants, at random states."""
    task = request.getfixturevalue(task_name)
    allocator = QPMinimaxAllocator() if minimax else QPAllocator()
    build = minimax_problem if minimax else allocation_problem
    for k, problem in enumerate(random_problems(task, rng, 6)):
        allocator.allocate(problem)
        assert allocator.weld_ticks == k + 1
        weld = allocator._weld
        assert weld is not None
        ref = build(problem, allocator.settings, allocator._rows)
        for name in ("H", "g", "A", "b", "C", "l", "u", "lb", "ub"):
            np.testing.assert_array_equal(getattr(weld.live, name), getattr(ref, name), name)
        assert weld.live.eq_blocks == ref.eq_blocks and weld.live.in_blocks == ref.in_blocks
        assert weld.live.variables == ref.variables


@pytest.mark.parametrize("minimax", [False, True])
def test_daqp_default_agrees_with_quadprog(heavy_problems, minimax):
    """The default solver (DAQP, called directly, on the preallocated QP) gives quadprog's
    allocation (an independent active-set solver on the builder's QP) to 1e-6 of the
    largest share, on the heavy task's recorded problems (ProxQP, the former default,
    differs from both by up to 7e-6 on the minimax ones: measured)."""
    allocator = QPMinimaxAllocator() if minimax else QPAllocator()
    assert allocator.settings.solver is Backend.DAQP
    build = minimax_problem if minimax else allocation_problem
    quadprog = make_solver(Backend.QUADPROG)
    for problem in heavy_problems[::8]:
        out = allocator.allocate(problem)
        other = quadprog.solve(build(problem, allocator.settings, allocator._rows))
        assert other.found and out.info["qp_failed"] == 0.0 and out.info["qp_relaxed"] == 0.0
        shares = other.x[: 6 * problem.n_arms].reshape(-1, 6)
        scale = max(1.0, float(np.max(np.abs(shares))))
        np.testing.assert_allclose(out.wrenches, shares, rtol=0, atol=1e-6 * scale)
    assert allocator.weld_ticks == len(heavy_problems[::8])


def test_friction_grasps_build_with_the_generic_builder(rng):
    """On friction grasps (cone rows) the allocation QP is the generic builder's, every tick
    (the preallocated weld QP does not cover the cones)."""
    task = assemble(load_scenario("two_panda_pads"), "augmented_object")
    (problem,) = random_problems(task, rng, 1)
    assert problem.has_contacts
    allocator = QPAllocator()
    allocator.allocate(problem)
    assert allocator.weld_ticks == 0 and allocator._weld is None
