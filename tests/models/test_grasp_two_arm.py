"""Two-arm grasp matrix, W_A^+, the internal-force projector P and the minimum-norm split."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

from coop_qp.api import make_scene
from coop_qp.models.grasp import (
    InternalSplit,
    grasp_inverse_two,
    grasp_matrix_two,
    min_norm_split,
    paper_projector,
    paper_weight,
    squeeze_wrench,
    transfer_matrix,
    two_arm_projector,
    weighted_right_inverse,
)
from coop_qp.models.rigid_object import GRAVITY
from coop_qp.spatial import wrench_shift


def _grasps(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    p_1, p_2 = rng.normal(0.0, 0.3, 3), rng.normal(0.0, 0.3, 3)
    com = rng.normal(0.0, 0.3, 3)
    return p_1, p_2, com


def test_closed_form_inverse_is_the_weighted_inverse(rng: np.random.Generator) -> None:
    """The printed W_A^+ equals A W^T (W A W^T)^-1 with the paper's A, and W W_A^+ = I."""
    for _ in range(5):
        p_1, p_2, com = _grasps(rng)
        W = grasp_matrix_two(p_1, p_2, com)
        G = grasp_inverse_two(p_1, p_2, com)
        alpha = rng.uniform(0.1, 10.0)
        np.testing.assert_allclose(G, weighted_right_inverse(W, paper_weight(alpha)), atol=1e-12)
        np.testing.assert_allclose(W @ G, np.eye(6), atol=1e-12)


def test_grasp_matrix_sums_wrenches_about_the_com(rng: np.random.Generator) -> None:
    """W F_c is the resultant of the grasp wrenches moved to the com (eqs. 2.1-2.2)."""
    p_1, p_2, com = _grasps(rng)
    F = rng.normal(size=12)
    expected = wrench_shift(p_1 - com) @ F[:6] + wrench_shift(p_2 - com) @ F[6:]
    np.testing.assert_allclose(grasp_matrix_two(p_1, p_2, com) @ F, expected, atol=1e-12)


def test_projector_does_not_depend_on_the_com(rng: np.random.Generator) -> None:
    """I - W_A^+ W is the same matrix for any com, equal to the paper's P of the grasps only."""
    p_1, p_2, _ = _grasps(rng)
    P = paper_projector(p_1, p_2)
    for _ in range(5):
        com = rng.normal(0.0, 1.0, 3)
        W = grasp_matrix_two(p_1, p_2, com)
        P_def = np.eye(12) - weighted_right_inverse(W, paper_weight()) @ W
        np.testing.assert_allclose(P_def, P, atol=1e-12)
        np.testing.assert_allclose(W @ P, 0.0, atol=1e-12)
    np.testing.assert_allclose(P @ P, P, atol=1e-12)
    assert np.linalg.matrix_rank(P) == 6


def test_projector_is_unit_covariant_unlike_moore_penrose(rng: np.random.Generator) -> None:
    """In millimetres P is the same physical map (S P S^-1); the Moore-Penrose one is not.

    (Both are independent of the reference point: W' = X W gives (X W)^+ = W^+ X^-1.)
    """
    p_1, p_2, com = _grasps(rng)
    k = 1000.0  # m -> mm: moments [N m] -> [N mm]
    S = np.diag(np.tile(np.r_[np.ones(3), k * np.ones(3)], 2))
    P_mm = paper_projector(k * p_1, k * p_2)
    np.testing.assert_allclose(P_mm, S @ paper_projector(p_1, p_2) @ np.linalg.inv(S), atol=1e-9)
    W, W_mm = grasp_matrix_two(p_1, p_2, com), grasp_matrix_two(k * p_1, k * p_2, k * com)
    mp = np.eye(12) - np.linalg.pinv(W) @ W
    mp_mm = np.eye(12) - np.linalg.pinv(W_mm) @ W_mm
    assert np.abs(mp_mm - S @ mp @ np.linalg.inv(S)).max() > 1e-2
    W_other = grasp_matrix_two(p_1, p_2, com + rng.normal(size=3))
    np.testing.assert_allclose(np.eye(12) - np.linalg.pinv(W_other) @ W_other, mp, atol=1e-9)


def test_squeeze_is_internal_for_any_com(rng: np.random.Generator) -> None:
    """A squeeze along the grasp line has zero resultant for any com and P f = f."""
    p_1, p_2, _ = _grasps(rng)
    f = squeeze_wrench(p_1, p_2, 20.0)
    for _ in range(3):
        np.testing.assert_allclose(
            grasp_matrix_two(p_1, p_2, rng.normal(size=3)) @ f, 0.0, atol=1e-12
        )
    np.testing.assert_allclose(paper_projector(p_1, p_2) @ f, f, atol=1e-12)
    # Each hand pushes towards the other with 20 N.
    d = (p_2 - p_1) / np.linalg.norm(p_2 - p_1)
    assert f[:3] @ d == pytest.approx(20.0)
    assert f[6:9] @ d == pytest.approx(-20.0)


def test_min_norm_split_matches_numerical_solvers(rng: np.random.Generator) -> None:
    """The corrected (4.19)-(4.20) is the minimizer found by lstsq and by SLSQP."""
    for _ in range(3):
        p_1, p_2, _ = _grasps(rng)
        v = rng.normal(0.0, 10.0, 6)
        split = min_norm_split(v, p_1, p_2)
        K = transfer_matrix(p_1, p_2)
        A = np.hstack([np.eye(6), K])  # u_1 + K u_2 = v
        np.testing.assert_allclose(split.u_1 + K @ split.u_2, v, atol=1e-10)
        u_lstsq = np.linalg.lstsq(A, v, rcond=None)[0]  # minimum-norm solution
        np.testing.assert_allclose(split.stacked, u_lstsq, atol=1e-9)
        res = minimize(
            lambda u: 0.5 * u @ u,
            np.zeros(12),
            jac=lambda u: u,
            constraints=[
                {"type": "eq", "fun": lambda u, A=A, v=v: A @ u - v, "jac": lambda u, A=A: A}
            ],
            method="SLSQP",
            options={"ftol": 1e-14, "maxiter": 200},
        )
        assert res.success
        np.testing.assert_allclose(split.stacked, res.x, atol=1e-6)


def test_printed_split_is_not_the_minimizer(rng: np.random.Generator) -> None:
    """Erratum: the printed (4.19) = (4.20) gives u_1 = u_2, which misses the constraint."""
    p_1, p_2, com = _grasps(rng)
    v = rng.normal(0.0, 10.0, 6)
    W = grasp_matrix_two(p_1, p_2, com)
    W_1, W_2 = W[:, :6], W[:, 6:]
    printed = np.linalg.solve(
        W_1 @ np.linalg.inv(W_2) + W_2 @ np.linalg.inv(W_1), np.linalg.solve(W_2, v)
    )
    K = np.linalg.solve(W_1, W_2)
    np.testing.assert_allclose(K, transfer_matrix(p_1, p_2), atol=1e-12)  # free of the com
    assert np.linalg.norm(printed + K @ printed - v) > 1e-3 * np.linalg.norm(v)


@pytest.mark.parametrize("task", ["panda_task", "ur5_task"])
def test_internal_wrench_measured_in_mujoco(task: str, request: pytest.FixtureRequest) -> None:
    """Hands commanded W_A^+ (object weight) + a 20 N squeeze: MuJoCo's welds measure P F_c = f_d."""
    asm = request.getfixturevalue(task)
    scene = make_scene(asm)
    sc = asm.scenario
    team = asm.team
    for i, q in enumerate(asm.q0):
        scene.set_arm_state(i, q)
    scene.set_object_pose(sc.object_pose.se3())
    pose = sc.object_pose.se3()
    hands = [a.terms(q, np.zeros(a.nv)) for a, q in zip(team.arms, asm.q0, strict=True)]
    p_1, p_2 = (h.pose.translation for h in hands)
    truth = sc.object.inertial
    com = pose.act(truth.com)
    weight = np.concatenate([-truth.mass * GRAVITY, np.zeros(3)])  # what the hands must supply
    f_d = squeeze_wrench(p_1, p_2, 20.0)
    u = grasp_inverse_two(p_1, p_2, com) @ weight + f_d
    # J^T u + g: the hand applies u (its own gravity is cancelled in joint space).
    scene.set_torques([h.J.T @ u[6 * i : 6 * i + 6] + h.g for i, h in enumerate(hands)])
    scene.forward()
    F_c = scene.grasp_wrenches().reshape(12)
    np.testing.assert_allclose(F_c, u, atol=0.05)  # static: the hands apply what they command
    np.testing.assert_allclose(paper_projector(p_1, p_2) @ F_c, f_d, atol=0.05)
    np.testing.assert_allclose(scene.data.qacc, 0.0, atol=1e-2)


def test_non_squeezing_projector_and_the_bending_pair(rng: np.random.Generator) -> None:
    """Both projectors annihilate W and keep a squeeze; holding a weight, W_A^+'s share is the
    non-squeezing one plus opposite wrist moments +-1/4 (p_2 - p_1) x F."""
    p_1, p_2, com = _grasps(rng)
    P_ns = two_arm_projector(InternalSplit.NON_SQUEEZING, p_1, p_2)
    np.testing.assert_allclose(
        two_arm_projector(InternalSplit.PAPER, p_1, p_2), paper_projector(p_1, p_2)
    )
    for c in (com, com + rng.normal(size=3)):
        np.testing.assert_allclose(grasp_matrix_two(p_1, p_2, c) @ P_ns, 0.0, atol=1e-12)
    np.testing.assert_allclose(P_ns @ P_ns, P_ns, atol=1e-12)
    f = squeeze_wrench(p_1, p_2, 20.0)
    np.testing.assert_allclose(P_ns @ f, f, atol=1e-12)
    # Hold a weight F at the midpoint of the grasps: paper share minus non-squeezing share.
    mid = 0.5 * (p_1 + p_2)
    F = np.array([0.0, 0.0, 30.0, 0.0, 0.0, 0.0])
    paper = grasp_inverse_two(p_1, p_2, mid) @ F
    W = grasp_matrix_two(p_1, p_2, mid)
    non_squeezing = (np.eye(12) - P_ns) @ np.linalg.lstsq(W, F, rcond=None)[0]
    bend = 0.25 * np.cross(p_2 - p_1, F[:3])
    np.testing.assert_allclose(
        paper - non_squeezing, np.r_[0, 0, 0, bend, 0, 0, 0, -bend], atol=1e-9
    )
