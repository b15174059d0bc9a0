"""Allocation problems built by the augmented-object controller from real arm states, and
what the allocator tests measure on them (torques, peak ratio, internal wrench)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from coop_qp.allocators import AllocationProblem
from coop_qp.controllers.augmented_object import AugmentedObjectController
from coop_qp.models.grasp import split_wrenches
from coop_qp.models.team import TeamState
from coop_qp.scenario.assembly import Assembly, assemble
from coop_qp.scenario.task_file import load_scenario
from coop_qp.spatial import wrench_shift

DATA = Path(__file__).parent / "data" / "qp_states.npz"
TASKS = ("panda_task", "ur5_task", "three_arm_task")  # fixtures of tests/conftest.py


def _split(v: np.ndarray, dofs: list[int]) -> tuple[np.ndarray, ...]:
    return tuple(np.split(v, np.cumsum(dofs)[:-1]))


def random_problems(
    task: Assembly, rng: np.random.Generator, count: int
) -> list[AllocationProblem]:
    """The controller's problems at seeded random states near the task's initial posture
    (joints within 0.2 rad of q0, velocities within 0.5 rad/s, times along the task)."""
    ctrl = task.controller
    assert isinstance(ctrl, AugmentedObjectController)
    ctrl.reset(TeamState(tuple(task.q0), tuple(np.zeros_like(q) for q in task.q0)))
    out = []
    for _ in range(count):
        q = tuple(q0 + rng.uniform(-0.2, 0.2, q0.size) for q0 in task.q0)
        qd = tuple(rng.uniform(-0.5, 0.5, q0.size) for q0 in task.q0)
        t = float(rng.uniform(0.0, task.scenario.duration))
        out.append(ctrl.object_command(t, TeamState(q, qd))[0].problem)
    return out


def heavy_task_problems() -> list[AllocationProblem]:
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


def arm_torques(problem: AllocationProblem, wrenches: np.ndarray) -> list[np.ndarray]:
    """``tau_i = J_i^T F_oi + base_i`` [N m]."""
    return [
        J.T @ w + base
        for J, w, base in zip(problem.jacobians, wrenches, problem.base_torques, strict=True)
    ]


def peak_ratio(problem: AllocationProblem, wrenches: np.ndarray) -> float:
    """Largest ``|tau_ij| / taubar_ij`` [-]."""
    return max(
        float(np.max(np.abs(tau) / lim))
        for tau, lim in zip(arm_torques(problem, wrenches), problem.torque_limits, strict=True)
    )


def internal_wrench(problem: AllocationProblem, wrenches: np.ndarray) -> np.ndarray:
    """Internal part (N, 6) of the grasp wrenches an allocation makes the hands apply (the
    package's non-squeezing decomposition): share minus own effector dynamics, moved from the
    operational point to the grasp point [N; N m]."""
    pts = problem.grasp_points
    grasp = np.array(
        [
            wrench_shift(problem.point - p) @ (w - own)
            for p, w, own in zip(pts, wrenches, problem.own_wrenches, strict=True)
        ]
    )
    return split_wrenches(grasp, pts).internal
