"""alpha applied to the load only: each arm produces its own effector dynamics, the
equal-effort shares split the object's wrench; it squeezes less than alpha on the heavy task."""

from __future__ import annotations

import numpy as np
import pytest
from allocation_problems import TASKS, internal_wrench, random_problems
from scipy.optimize import linprog

from coop_qp.allocators import AlphaAllocator, AlphaLoadAllocator


@pytest.mark.parametrize("task_name", TASKS)
def test_own_dynamics_plus_minimax_shares_of_the_load(request, rng, task_name):
    """``F_oi - own_i = alpha_i F_l`` with the alpha that minimizes ``max_i alpha_i r_i``,
    ``r_i`` the effort arm i needs for ``F_l`` alone (scipy linprog), and ``sum F_oi = F_o``."""
    task = request.getfixturevalue(task_name)
    for p in random_problems(task, rng, 10):
        a = AlphaLoadAllocator().allocate(p)
        n = p.n_arms
        r = np.array(
            [
                np.max(np.abs(J.T @ p.load_wrench) / lim)
                for J, lim in zip(p.jacobians, p.torque_limits)
            ]
        )
        lp = linprog(
            c=np.r_[np.zeros(n), 1.0],
            A_ub=np.hstack([np.diag(r), -np.ones((n, 1))]),
            b_ub=np.zeros(n),
            A_eq=[np.r_[np.ones(n), 0.0]],
            b_eq=[1.0],
            bounds=[(0, None)] * (n + 1),
            method="highs",
        )
        np.testing.assert_allclose(a.alpha, lp.x[:n], atol=1e-8)
        expected = np.array(p.own_wrenches) + lp.x[:n, None] * p.load_wrench[None, :]
        np.testing.assert_allclose(a.wrenches, expected, atol=1e-7 * np.abs(p.F_o).max())
        np.testing.assert_allclose(a.wrenches.sum(axis=0), p.F_o, atol=1e-9 * np.abs(p.F_o).max())


def test_squeezes_less_than_alpha_on_the_heavy_task(heavy_problems):
    """On the heavy task's recorded states, alpha_load's internal force (RMS over ticks and
    grasps) is below alpha's: alpha makes each arm carry part of the other's dynamics."""

    def rms(allocator):
        f = [internal_wrench(p, allocator.allocate(p).wrenches)[:, :3] for p in heavy_problems]
        return float(np.sqrt(np.mean(np.sum(np.square(f), axis=-1))))

    load, full = rms(AlphaLoadAllocator()), rms(AlphaAllocator())
    assert load < 0.9 * full, (load, full)
