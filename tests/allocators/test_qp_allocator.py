"""The QP allocator: same interface as alpha; shares F_o exactly, within the torque limits
and the internal-wrench bounds, where alpha exceeds a limit."""

from __future__ import annotations

import dataclasses

import numpy as np
from allocation_problems import internal_wrench, peak_ratio
from qp_stubs import BrokenSolver

from coop_qp.allocators import AlphaAllocator
from coop_qp.allocators.qp import QPAllocator, QPAllocatorSettings, allocation_problem
from coop_qp.allocators.registry import make_allocator
from coop_qp.qp.solver import Backend, make_solver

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
