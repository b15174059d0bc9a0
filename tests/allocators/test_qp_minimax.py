"""The minimax QP allocator: its peak torque ratio is the LP minimax optimum (up to the
tie-breaking effort term's bound), a second solver agrees, the limits hold."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from allocation_problems import TASKS, arm_torques, internal_wrench, peak_ratio, random_problems
from scipy.optimize import linprog

from coop_qp.allocators import (
    AllocationProblem,
    QPMinimaxAllocator,
    QPMinimaxAllocatorSettings,
)
from coop_qp.allocators.qp_minimax import minimax_problem
from coop_qp.allocators.registry import make_allocator
from coop_qp.models.grasp import non_squeezing_projector
from coop_qp.qp.solver import Backend, make_solver
from coop_qp.spatial import wrench_shift


def _effort(problem: AllocationProblem, wrenches: np.ndarray) -> float:
    return sum(
        float(np.sum((tau / lim) ** 2))
        for tau, lim in zip(arm_torques(problem, wrenches), problem.torque_limits, strict=True)
    )


def _lp(problem: AllocationProblem, force: float, moment: float) -> tuple[float, np.ndarray]:
    """``min t`` s.t. ``sum F_i = F_o``, ``|tau_ij / taubar_ij| <= t``, internal wrench within
    the bounds, written from the problem's arrays for scipy's HiGHS; returns (t, wrenches)."""
    n_arms = problem.n_arms
    n = 6 * n_arms + 1
    rows, rhs = [], []
    for i, (J, lim, b) in enumerate(
        zip(problem.jacobians, problem.torque_limits, problem.base_torques, strict=True)
    ):
        for sign in (1.0, -1.0):
            R = np.zeros((J.shape[1], n))
            R[:, 6 * i : 6 * i + 6] = sign * J.T / lim[:, None]
            R[:, -1] = -1.0
            rows.append(R)
            rhs.append(-sign * b / lim)
    pts = problem.grasp_points
    shift = np.zeros((6 * n_arms, n))
    own = np.concatenate(problem.own_wrenches)
    for i, p in enumerate(pts):
        shift[6 * i : 6 * i + 6, 6 * i : 6 * i + 6] = wrench_shift(problem.point - p)
    P = non_squeezing_projector(pts) @ shift  # internal wrench = P x - P own
    bound = np.tile(np.r_[np.full(3, force), np.full(3, moment)], n_arms)
    c0 = P[:, : 6 * n_arms] @ own
    rows += [P, -P]
    rhs += [bound + c0, bound - c0]
    A_eq = np.zeros((6, n))
    A_eq[:, :-1] = np.tile(np.eye(6), n_arms)
    res = linprog(
        c=np.r_[np.zeros(n - 1), 1.0],
        A_ub=np.vstack(rows),
        b_ub=np.concatenate(rhs),
        A_eq=A_eq,
        b_eq=problem.F_o,
        bounds=[(None, None)] * (n - 1) + [(0, None)],
        method="highs",
    )
    assert res.status == 0, res.message
    return float(res.x[-1]), res.x[:-1].reshape(n_arms, 6)


def test_registered_as_qp_minimax():
    """``allocator = "qp_minimax"`` names this allocator."""
    assert isinstance(make_allocator("qp_minimax"), QPMinimaxAllocator)


@pytest.mark.parametrize("task_name", TASKS)
def test_peak_is_the_lp_minimax_optimum(request, rng, task_name):
    """On real arm states the peak ratio ``t`` is within the effort term's bound of the LP
    optimum: ``t* <= t_lp <= t <= t_lp + (w_e / w_t) E(x_lp)`` (E: summed squared ratios),
    the shares sum to F_o and the internal wrench is within its bounds."""
    task = request.getfixturevalue(task_name)
    s = QPMinimaxAllocatorSettings()
    alloc = QPMinimaxAllocator()
    for p in random_problems(task, rng, 8):
        t_lp, x_lp = _lp(p, s.internal_force, s.internal_moment)
        if t_lp > 0.95:
            continue  # over the limits: tracking gives way (tested below)
        a = alloc.allocate(p)
        assert a.info["qp_relaxed"] == 0.0
        t = peak_ratio(p, a.wrenches)
        slack = s.effort_weight / s.peak_weight * _effort(p, x_lp)
        assert t_lp - 1e-6 <= t <= t_lp + slack + 1e-6, (t, t_lp, slack)
        np.testing.assert_allclose(a.wrenches.sum(axis=0), p.F_o, atol=1e-8 * np.abs(p.F_o).max())
        internal = internal_wrench(p, a.wrenches)
        assert np.abs(internal[:, :3]).max() <= s.internal_force + 1e-5
        assert np.abs(internal[:, 3:]).max() <= s.internal_moment + 1e-5


def test_lowest_peak_of_the_allocators_within_the_same_bounds(heavy_problems):
    """On the heavy task the minimax peak is never above 1, and not above (1e-3) the peak of
    any other allocator whose allocation keeps the same internal-wrench bounds."""
    s = QPMinimaxAllocatorSettings()
    alloc = QPMinimaxAllocator()
    others = [make_allocator(n) for n in ("alpha", "alpha_load", "min_torque", "pinv", "qp")]
    compared = 0
    for p in heavy_problems:
        t = peak_ratio(p, alloc.allocate(p).wrenches)
        assert t <= 1.0
        for other in others:
            w = other.allocate(p).wrenches
            internal = internal_wrench(p, w)
            if (
                np.abs(internal[:, :3]).max() <= s.internal_force
                and np.abs(internal[:, 3:]).max() <= s.internal_moment
            ):
                compared += 1
                assert t <= peak_ratio(p, w) + 1e-3, other.name
    assert compared > len(heavy_problems)  # the qp allocator keeps them on every state


@pytest.mark.parametrize("backend", [Backend.QUADPROG, Backend.DAQP])
def test_matches_an_independent_solver(heavy_problems, backend):
    """ProxQP (persistent) and a qpsolvers active-set backend give the same peak (1e-6), the
    same torque ratios (1e-5) and the same wrenches (1e-4 relative: along a squeeze the cost
    is nearly flat, its curvature ``w_e |J^T / taubar|^2``, so ProxQP's stopping tolerance
    leaves up to a millinewton there)."""
    settings = QPMinimaxAllocatorSettings()
    prox, ref = make_solver(Backend.PROXQP), make_solver(backend)
    for p in heavy_problems[::15]:
        qp = minimax_problem(p, settings)
        a, b = prox.solve(qp), ref.solve(qp)
        assert a.found and b.found
        assert a.x[-1] == pytest.approx(b.x[-1], abs=1e-6)
        ratios = [
            np.concatenate(
                [
                    tau / lim
                    for tau, lim in zip(arm_torques(p, x[:-1].reshape(-1, 6)), p.torque_limits)
                ]
            )
            for x in (a.x, b.x)
        ]
        np.testing.assert_allclose(ratios[0], ratios[1], atol=1e-5)
        np.testing.assert_allclose(a.x[:-1], b.x[:-1], atol=1e-4 * np.abs(b.x).max())


def test_impossible_f_o_gives_way_not_the_limits(heavy_problems):
    """Ten times the object wrench: the sum gives way, the peak stays within 1, relaxed."""
    p = heavy_problems[len(heavy_problems) // 2]
    big = dataclasses.replace(p, F_o=10.0 * p.F_o)
    a = QPMinimaxAllocator().allocate(big)
    assert a.info["qp_relaxed"] == 1.0 and a.info["qp_failed"] == 0.0
    assert peak_ratio(big, a.wrenches) <= 1.0 + 1e-6
    assert np.linalg.norm(a.wrenches.sum(axis=0) - big.F_o) > 0.1 * np.linalg.norm(big.F_o)


def test_rejects_non_positive_weights():
    """A zero weight is an error naming the field."""
    with pytest.raises(
        ValueError, match=r"^QPMinimaxAllocatorSettings.effort_weight must be positive, got 0.0.$"
    ):
        QPMinimaxAllocatorSettings(effort_weight=0.0)
