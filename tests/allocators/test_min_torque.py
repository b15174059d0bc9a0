"""The limit-weighted minimum-torque split: the KKT solution of its equality-constrained
least squares, and the adaptive paper's corrected two-arm minimum-norm split in the paper's
coordinates."""

from __future__ import annotations

import re

import numpy as np
import pytest
from allocation_problems import TASKS, arm_torques, random_problems
from scipy.stats import ortho_group

from coop_qp.allocators import AllocationProblem, EqualAllocator, MinTorqueAllocator
from coop_qp.exceptions import SingularConfigurationError
from coop_qp.models.grasp import min_norm_split
from coop_qp.spatial import twist_shift, wrench_shift


def _kkt(problem: AllocationProblem) -> np.ndarray:
    """``min sum |W_i (J_i^T F_i + b_i)|^2 s.t. sum F_i = F_o`` from its full KKT system."""
    n_arms = problem.n_arms
    n = 6 * n_arms
    H = np.zeros((n, n))
    g = np.zeros(n)
    for i, (J, lim, b) in enumerate(
        zip(problem.jacobians, problem.torque_limits, problem.base_torques, strict=True)
    ):
        A = J.T / lim[:, None]  # W_i J_i^T
        H[6 * i : 6 * i + 6, 6 * i : 6 * i + 6] = 2 * A.T @ A
        g[6 * i : 6 * i + 6] = 2 * A.T @ (b / lim)
    S = np.tile(np.eye(6), n_arms)
    K = np.block([[H, S.T], [S, np.zeros((6, 6))]])
    x = np.linalg.solve(K, np.concatenate([-g, problem.F_o]))
    return x[:n].reshape(n_arms, 6)


def _cost(problem: AllocationProblem, wrenches: np.ndarray) -> float:
    return sum(
        float(np.sum((tau / lim) ** 2))
        for tau, lim in zip(arm_torques(problem, wrenches), problem.torque_limits, strict=True)
    )


@pytest.mark.parametrize("task_name", TASKS)
def test_equals_the_kkt_solution(request, rng, task_name):
    """On real arm states (Panda, UR5, three arms), base torques included, the closed form
    equals the KKT solution (1e-9 relative) and sums to F_o."""
    task = request.getfixturevalue(task_name)
    for p in random_problems(task, rng, 10):
        assert any(np.abs(b).max() > 0.1 for b in p.base_torques)  # the base terms matter
        a = MinTorqueAllocator().allocate(p)
        ref = _kkt(p)
        np.testing.assert_allclose(a.wrenches, ref, atol=1e-9 * np.abs(ref).max())
        np.testing.assert_allclose(a.wrenches.sum(axis=0), p.F_o, atol=1e-9 * np.abs(p.F_o).max())
        assert _cost(p, a.wrenches) <= _cost(p, EqualAllocator().allocate(p).wrenches)


def _paper_coordinates(rng, F_o, scale=1.0, base_torques=None) -> AllocationProblem:
    """Two arms whose grasp Jacobians are orthogonal 6 x 6 matrices (so ``|J^T u| = |u|``:
    the paper's coordinates), equal limits ``scale``, operational point at grasp 1."""
    pts = rng.normal(size=(2, 3)) * 0.3
    point = pts[0]
    grasp_jacobians = [ortho_group.rvs(6, random_state=rng) for _ in range(2)]
    # The operational point on arm i's hand: J_i = X(O - p_i) J_grasp_i.
    jac = tuple(twist_shift(point - p) @ Q for p, Q in zip(pts, grasp_jacobians, strict=True))
    return AllocationProblem(
        F_o=np.asarray(F_o, dtype=float),
        jacobians=jac,
        torque_limits=(np.full(6, scale), np.full(6, scale)),
        own_wrenches=(np.zeros(6), np.zeros(6)),
        load_wrench=np.asarray(F_o, dtype=float),
        grasp_points=pts,
        point=point,
        base_torques=base_torques or (np.zeros(6), np.zeros(6)),
    )


def test_two_arms_in_the_papers_coordinates_give_the_corrected_min_norm_split(rng):
    """Two arms with orthogonal grasp Jacobians, W = I (and W = I / 80 N m), no base torques,
    operational point at grasp 1: the hands' wrenches equal the corrected (4.19)-(4.20)
    ``u_1 = (I + K K^T)^-1 v``, ``u_2 = K^T u_1`` with ``v = F_o``. With base torques the
    split departs from it."""
    for _ in range(20):
        F_o = rng.normal(size=6) * 20
        for scale in (1.0, 80.0):
            p = _paper_coordinates(rng, F_o, scale)
            w = MinTorqueAllocator().allocate(p).wrenches
            u = [wrench_shift(p.point - pt) @ wi for pt, wi in zip(p.grasp_points, w, strict=True)]
            paper = min_norm_split(F_o, p.grasp_points[0], p.grasp_points[1])
            np.testing.assert_allclose(u[0], paper.u_1, atol=1e-9 * np.abs(F_o).max())
            np.testing.assert_allclose(u[1], paper.u_2, atol=1e-9 * np.abs(F_o).max())
    p = _paper_coordinates(rng, F_o, 1.0, (rng.normal(size=6) * 5, np.zeros(6)))
    w = MinTorqueAllocator().allocate(p).wrenches
    paper = min_norm_split(F_o, p.grasp_points[0], p.grasp_points[1])
    assert np.linalg.norm(w[0] - paper.u_1) > 0.1


def test_a_rank_deficient_arm_is_an_error(panda_task, rng):
    """An arm whose Jacobian has a zero row cannot be weighted: SingularConfigurationError."""
    p = random_problems(panda_task, rng, 1)[0]
    J = p.jacobians[1].copy()
    J[2] = 0.0
    bad = AllocationProblem(**{**p.__dict__, "jacobians": (p.jacobians[0], J)})
    with pytest.raises(
        SingularConfigurationError,
        match=re.escape(
            "the limit-weighted Jacobian product J W^2 J^T of robot 'arm 1' is singular"
        ),
    ):
        MinTorqueAllocator().allocate(bad)
