"""The Moore-Penrose split: least summed squared grasp wrenches (SVD minimum-norm solution),
independent of the reference point, dependent on the unit of length."""

from __future__ import annotations

import re

import numpy as np
import pytest
from allocation_problems import TASKS, random_problems

from coop_qp.allocators import AllocationProblem, PinvAllocator
from coop_qp.models.grasp import grasp_matrix
from coop_qp.spatial import wrench_shift


def _grasp_wrenches(problem: AllocationProblem, wrenches: np.ndarray) -> np.ndarray:
    """What each hand applies to the object (share minus own dynamics), about its grasp."""
    return np.array(
        [
            wrench_shift(problem.point - p) @ (w - own)
            for p, w, own in zip(problem.grasp_points, wrenches, problem.own_wrenches, strict=True)
        ]
    )


@pytest.mark.parametrize("task_name", TASKS)
def test_equals_the_minimum_norm_solution(request, rng, task_name):
    """The grasp wrenches are numpy's SVD minimum-norm solution of ``W F_c = F_l`` with W
    about the operational point (the allocator takes it about the centroid), and the
    shares sum to F_o."""
    task = request.getfixturevalue(task_name)
    for p in random_problems(task, rng, 10):
        a = PinvAllocator().allocate(p)
        W = grasp_matrix(p.grasp_points, p.point)
        ref = np.linalg.lstsq(W, p.load_wrench, rcond=None)[0].reshape(-1, 6)
        np.testing.assert_allclose(
            _grasp_wrenches(p, a.wrenches), ref, atol=1e-9 * np.abs(ref).max()
        )
        np.testing.assert_allclose(a.wrenches.sum(axis=0), p.F_o, atol=1e-9 * np.abs(p.F_o).max())


def test_independent_of_the_reference_point(panda_task, rng):
    """The minimum-norm grasp wrenches are the same with W and F_l taken about any point."""
    for p in random_problems(panda_task, rng, 10):
        W = grasp_matrix(p.grasp_points, p.point)
        base = np.linalg.pinv(W) @ p.load_wrench
        far = p.point + rng.normal(size=3) * 2.0
        moved = np.linalg.pinv(grasp_matrix(p.grasp_points, far)) @ (
            wrench_shift(p.point - far) @ p.load_wrench
        )
        np.testing.assert_allclose(moved, base, atol=1e-9 * np.abs(base).max())


def test_depends_on_the_unit_of_length(panda_task, rng):
    """In millimetres (L = 1 mm) the split is numpy's minimum-norm solution of the problem
    written in mm and N mm, and differs from the SI one by more than 1 N."""
    for p in random_problems(panda_task, rng, 5):
        si = _grasp_wrenches(p, PinvAllocator().allocate(p).wrenches)
        mm = _grasp_wrenches(p, PinvAllocator(length_unit=1e-3).allocate(p).wrenches)
        F_mm = p.load_wrench * np.r_[np.ones(3), np.full(3, 1e3)]  # N, N mm
        W_mm = grasp_matrix(p.grasp_points * 1e3, p.point * 1e3)
        ref = np.linalg.lstsq(W_mm, F_mm, rcond=None)[0].reshape(-1, 6)
        ref[:, 3:] *= 1e-3  # N mm -> N m
        np.testing.assert_allclose(mm, ref, atol=1e-7 * np.abs(ref).max())
        assert np.abs(mm[:, :3] - si[:, :3]).max() > 1.0


def test_rejects_a_bad_unit():
    """A non-positive unit of length is an error naming the value."""
    with pytest.raises(
        ValueError, match=re.escape("length_unit must be a positive length [m], got 0.0.")
    ):
        PinvAllocator(length_unit=0.0)
