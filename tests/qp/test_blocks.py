"""The QP blocks (coop_qp/qp/cooperative/blocks.py): compiled and interpreted alike, and
their QP's answer checked by a second solver and by its own physics."""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers
from fast_paths import with_blocks

from coop_qp.controllers.qp import QPController, QPParams
from coop_qp.kernels import JIT
from coop_qp.models.team import TeamState
from coop_qp.qp.cooperative import blocks
from coop_qp.scenario.assembly import assemble
from coop_qp.scenario.task_file import load_scenario


def _filled(task: str, rng: np.random.Generator) -> tuple[QPController, TeamState]:
    """A controller of ``task`` whose blocks have filled the QP of a random state near the
    task's initial grasp configuration."""
    a = assemble(load_scenario(task))
    ctrl = with_blocks(QPController(a.team, a.trajectory, QPParams(time_budget=20.0)))
    arms = ctrl.team.arms
    s = TeamState(
        tuple(q + rng.normal(0, 0.02, q.size) for q in a.q0),
        tuple(rng.normal(0, 0.1, x.nv) for x in arms),
    )
    ctrl.reset(s)
    assert ctrl.fast is not None
    offset = rng.normal(0, 1.0, 6 * len(arms))
    assert ctrl.fast.problem(0.4, s, ctrl.q_posture, offset) is not None
    return ctrl, s


@pytest.mark.skipif(not JIT, reason="compares the compiled blocks with the interpreted ones")
@pytest.mark.parametrize("task", ["heavy_two_panda", "two_panda_pads", "three_arm_box"])
def test_interpreted_blocks_equal_compiled(task, rng):
    """The blocks run as plain Python (what COOP_QP_NO_JIT runs) fill the same matrices as
    the compiled ones, to 1e-12."""
    ctrl, _ = _filled(task, rng)
    f = ctrl.fast
    assert f is not None
    compiled = f.snapshot()
    f.qp.H[...] = np.nan  # whatever the interpreted blocks leave unwritten shows
    ok = blocks.build_weighted.py_func(
        f.arms, f.object, f.target, f.weights, f.internal, f.pads, f.qp
    )
    assert ok
    interpreted = f.snapshot()
    for name in ("H", "g", "A", "b", "C", "l", "u"):
        np.testing.assert_allclose(
            getattr(interpreted, name), getattr(compiled, name), rtol=0, atol=1e-12
        )


@pytest.mark.parametrize("task", ["heavy_two_panda", "two_panda_pads", "three_arm_box"])
def test_solution_agrees_with_a_second_solver_and_meets_its_physics(task, rng):
    """The blocks' QP solved by the controller (DAQP) and by ProxQP through qpsolvers gives
    the same torques to 1e-6 of the limits; the decoded torques satisfy each arm's dynamics
    with the planned wrenches (``M qdd + nle + D qd + c - tau = -J^T F``, Pinocchio's M and
    nle recomputed here) and the planned wrenches satisfy the object's Newton-Euler rows."""
    ctrl, s = _filled(task, rng)
    f = ctrl.fast
    assert f is not None
    p = f.snapshot()
    ours = ctrl.solver.solve(f.live)
    assert ours.level == 0, ours.solution.status
    x = qpsolvers.solve_qp(
        p.H, p.g, np.vstack([p.C[np.isfinite(p.u)], -p.C[np.isfinite(p.l)]]),
        np.concatenate([p.u[np.isfinite(p.u)], -p.l[np.isfinite(p.l)]]), p.A, p.b,
        solver="proxqp", eps_abs=1e-10, eps_rel=0.0,
    )  # fmt: skip
    assert x is not None
    tau_ours, _, _ = f.decode(ours.solution.x)
    tau_prox, _, _ = f.decode(x)
    layout = ctrl.layout
    for i, arm in enumerate(ctrl.team.arms):
        lim = arm.limits.torque
        np.testing.assert_allclose(tau_ours[i] / lim, tau_prox[i] / lim, atol=1e-6)
        # Arm dynamics with Pinocchio's own terms at this state.
        import pinocchio as pin

        qdd = ours.solution.x[layout.qdd[i]]
        F = ours.solution.x[layout.F[i]]
        M = pin.crba(arm.model, arm.data, s.q[i])
        M = np.triu(M) + np.triu(M, 1).T
        nle = pin.nonLinearEffects(arm.model, arm.data, s.q[i], s.qd[i])
        J = f.arms.J[i, :, : arm.nv]
        comp = f.qp.bias[i, : arm.nv] - f.arms.nle[i, : arm.nv]
        tau = M @ qdd + nle + comp + J.T @ F
        clipped = np.clip(tau, -lim, lim)
        np.testing.assert_allclose(tau_ours[i], clipped, atol=1e-6 * float(np.max(lim)))
    # The object's Newton-Euler rows hold at the solution (the hard equalities).
    assert np.max(np.abs(p.A @ ours.solution.x - p.b)) < 1e-8
