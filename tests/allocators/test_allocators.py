"""Khatib's closed-form alpha allocation (eqs. 30-37), the equal split and the
non-squeezing split."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

from coop_qp.allocators import (
    AllocationProblem,
    AlphaAllocator,
    EqualAllocator,
    NonSqueezingAllocator,
)
from coop_qp.allocators.alpha import alpha_beta_form, alpha_from_ratios, effort_ratios
from coop_qp.models.grasp import grasp_matrix, split_wrenches
from coop_qp.spatial import wrench_shift


def _problem(rng, n_arms=2, F_o=None, limits_scale=None):
    jac = tuple(rng.normal(size=(6, 7)) for _ in range(n_arms))
    limits = tuple(
        np.full(7, 10.0 * (1 if limits_scale is None else limits_scale[i])) for i in range(n_arms)
    )
    F = rng.normal(size=6) * 10 if F_o is None else np.asarray(F_o, dtype=float)
    pts = rng.normal(size=(n_arms, 3)) * 0.2
    return AllocationProblem(
        F_o=F,
        jacobians=jac,
        torque_limits=limits,
        own_wrenches=tuple(np.zeros(6) for _ in range(n_arms)),
        load_wrench=F.copy(),
        grasp_points=pts,
        point=pts.mean(axis=0),
    )


@pytest.mark.parametrize("n_arms", [2, 3, 5])
def test_alpha_sums_to_one_is_positive_and_matches_the_beta_form(rng, n_arms):
    """alpha sums to one, is positive, and equals the paper's product form (eq. 36)."""
    for _ in range(50):
        p = _problem(rng, n_arms)
        a = AlphaAllocator().allocate(p)
        assert a.alpha.sum() == pytest.approx(1.0, abs=1e-12)
        assert np.all(a.alpha > 0)
        np.testing.assert_allclose(a.alpha, alpha_beta_form(effort_ratios(p)), rtol=1e-10)
        np.testing.assert_allclose(a.wrenches.sum(axis=0), p.F_o, atol=1e-12)


def test_alpha_loads_the_weaker_arm_less(rng):
    """Halving an arm's torque limits halves its share relative to an identical arm."""
    p = _problem(rng, 2, limits_scale=[1.0, 0.5])
    p = AllocationProblem(**{**p.__dict__, "jacobians": (p.jacobians[0], p.jacobians[0])})
    a = AlphaAllocator().allocate(p)
    assert a.alpha[1] < a.alpha[0]
    assert a.alpha[0] / a.alpha[1] == pytest.approx(2.0)


def test_alpha_equalizes_effort_as_the_minimax_optimum(rng):
    """alpha solves min_alpha max_i alpha_i r_i s.t. sum alpha = 1, alpha >= 0 (checked with
    scipy's linprog): the equal-effort property of eqs. 30-37."""
    for _ in range(20):
        r = rng.uniform(0.1, 5.0, 4)
        # variables [alpha_1..4, t]; minimize t; alpha_i r_i - t <= 0.
        A_ub = np.hstack([np.diag(r), -np.ones((4, 1))])
        res = linprog(
            c=[0, 0, 0, 0, 1],
            A_ub=A_ub,
            b_ub=np.zeros(4),
            A_eq=[[1, 1, 1, 1, 0]],
            b_eq=[1],
            bounds=[(0, None)] * 5,
            method="highs",
        )
        np.testing.assert_allclose(alpha_from_ratios(r), res.x[:4], atol=1e-8)


def test_alpha_edge_cases():
    """F_o = 0 gives equal shares; arms with r_i = 0 take everything; an arm that cannot
    help (r_i infinite) gets nothing; no arm able to help is an error."""
    np.testing.assert_allclose(alpha_from_ratios([0.0, 0.0, 0.0]), [1 / 3] * 3)
    np.testing.assert_allclose(alpha_from_ratios([0.0, 2.0, 0.0]), [0.5, 0.0, 0.5])
    np.testing.assert_allclose(alpha_from_ratios([np.inf, 1.0, 3.0]), [0.0, 0.75, 0.25])
    with pytest.raises(ValueError, match="no arm can produce the object wrench"):
        alpha_from_ratios([np.inf, np.inf])
    with pytest.raises(ValueError, match="non-negative"):
        alpha_from_ratios([-1.0, 1.0])
    # The product form overflows where the quotient form does not.
    r = np.full(400, 1e3)
    assert np.all(np.isfinite(alpha_from_ratios(r)))
    with np.errstate(over="ignore", invalid="ignore"):
        assert not np.all(np.isfinite(alpha_beta_form(r)))


def test_equal_split(rng):
    """The equal allocator gives every arm F_o / N."""
    p = _problem(rng, 3)
    a = EqualAllocator().allocate(p)
    np.testing.assert_allclose(a.wrenches, np.tile(p.F_o / 3, (3, 1)))


def test_non_squeezing_split_commands_no_internal_wrench(rng):
    """The non-squeezing allocator's grasp wrenches (own dynamics removed) have zero
    internal part under the package's decomposition."""
    for n in (2, 3, 4):
        p = _problem(rng, n)
        a = NonSqueezingAllocator().allocate(p)
        np.testing.assert_allclose(
            a.wrenches.sum(axis=0) * 0
            + grasp_matrix(p.grasp_points, p.point)
            @ np.concatenate(
                [wrench_shift(p.point - pt) @ w for pt, w in zip(p.grasp_points, a.wrenches)]
            ),
            p.F_o,
            atol=1e-9,
        )
        at_grasps = np.array(
            [wrench_shift(p.point - pt) @ w for pt, w in zip(p.grasp_points, a.wrenches)]
        )
        assert np.abs(split_wrenches(at_grasps, p.grasp_points).internal).max() < 1e-9
