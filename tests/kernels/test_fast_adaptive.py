"""The adaptive controller's compiled tick against its readable reference code over
sequences of ticks (estimates, force integral and commands included), and the fallback."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from coop_qp.controllers import fast_adaptive
from coop_qp.controllers.adaptive import AdaptiveController, AdaptiveParams, MassSupport
from coop_qp.exceptions import StateError
from coop_qp.kernels import JIT
from coop_qp.models.grasp import InternalSplit, MotionSplitRule
from coop_qp.models.team import TeamState
from coop_qp.scenario.assembly import assemble
from coop_qp.scenario.task_file import load_scenario

needs_jit = pytest.mark.skipif(not JIT, reason="numba missing or COOP_QP_NO_JIT=1")
TYPES = (AdaptiveController, AdaptiveParams)


def _pair(task: str, **params: object) -> tuple[AdaptiveController, AdaptiveController]:
    """Two controllers of a task: the fast path and the reference (fast = None)."""
    sc = load_scenario(task)
    assert isinstance(sc.controller.params, AdaptiveParams)
    p = dataclasses.replace(sc.controller.params, **params)
    sc = dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, params=p))
    fast, ref = assemble(sc).controller, assemble(sc).controller
    assert isinstance(fast, AdaptiveController) and isinstance(ref, AdaptiveController)
    ref.fast = None
    return fast, ref


def _close(a: np.ndarray, b: np.ndarray, tol: float = 1e-9) -> bool:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    same_nan = np.array_equal(np.isnan(a), np.isnan(b))
    scale = max(1.0, float(np.nanmax(np.abs(b))) if np.any(np.isfinite(b)) else 1.0)
    return same_nan and bool(np.nanmax(np.abs(a - b), initial=0.0) <= tol * scale)


def _run_both(fast: AdaptiveController, ref: AdaptiveController, ticks: int, wrenches: bool
              ) -> None:  # fmt: skip
    """Drive both controllers with the same states (a slow joint motion near home, wrist
    wrenches) and compare every output and the state they keep."""
    assert fast.fast is not None, fast.fast_path_refusal
    rng = np.random.default_rng(7)
    arms = fast.team.arms
    q0 = [a.home + rng.normal(0, 0.05, a.nv) for a in arms]
    qd = [rng.normal(0, 0.3, a.nv) for a in arms]
    start = TeamState(tuple(q0), tuple(qd))
    fast.reset(start)
    ref.reset(start)
    for k in range(ticks):
        t = 0.3 + 1e-3 * k
        q = tuple(q + 1e-3 * k * v for q, v in zip(q0, qd, strict=True))
        W = rng.normal(0, 10, (2, 6)) if wrenches else None
        state = TeamState(q, tuple(qd), W)
        a, b = fast.compute(t, state), ref.compute(t, state)
        for x, y in zip(a.torques, b.torques, strict=True):
            assert _close(x, y)
        assert a.info.keys() == b.info.keys()
        for key in b.info:
            assert _close(a.info[key], b.info[key]), key
        assert _close(fast.theta, ref.theta) and _close(fast.force_integral, ref.force_integral)
        assert fast.last is not None and ref.last is not None
        assert _close(fast.last.motion, ref.last.motion)
        assert _close(fast.last.internal, ref.last.internal)
        assert _close(fast.last.reference.a_r, ref.last.reference.a_r)


@needs_jit
@pytest.mark.parametrize("task", ["adaptive_two_panda", "adaptive_two_ur5"])
def test_fast_equals_reference_over_ticks(task: str) -> None:
    """60 ticks with wrist wrenches: torques, estimates, force integral, commands to 1e-9."""
    fast, ref = _pair(task, gamma=200.0)
    _run_both(fast, ref, 60, wrenches=True)


@needs_jit
@pytest.mark.parametrize(
    "params",
    [
        {"motion_split": MotionSplitRule.TORQUE_WEIGHTED},
        {"internal_split": InternalSplit.NON_SQUEEZING, "kf_p": 0.0},
        {"force_control": False, "adaptation": False},
        {"projection": False, "freeze_when_saturated": False, "gamma": 500.0},
        {"f_d_amplitude": 5.0, "f_d_ramp": 0.0, "friction_compensation": False},
        {
            "mass_support": MassSupport.ELLIPSOID,
            "support_semi_axes": np.array([0.1, 0.12, 0.08]),
            "density_max": 500.0,
            "gamma": 500.0,
        },
        {"mass_support": MassSupport.ANY, "density_max": None, "gamma": 500.0},
    ],
)
def test_fast_equals_reference_options(params: dict) -> None:
    """The controller's options toggled: the same outputs and state to 1e-9."""
    fast, ref = _pair("adaptive_two_panda", **params)
    _run_both(fast, ref, 25, wrenches=True)


@needs_jit
def test_fast_equals_reference_without_wrenches() -> None:
    """No wrist wrenches (feedforward only, internal wrench NaN): the same outputs."""
    fast, ref = _pair("adaptive_two_panda")
    _run_both(fast, ref, 20, wrenches=False)


@needs_jit
def test_fallback_on_non_finite_state_changes_nothing() -> None:
    """A NaN joint position: the fast path declines before changing the controller's state
    and the reference raises its StateError."""
    fast, _ = _pair("adaptive_two_panda")
    arms = fast.team.arms
    state = TeamState(tuple(a.home for a in arms), tuple(np.zeros(a.nv) for a in arms))
    fast.reset(state)
    fast.compute(0.0, state)
    theta, t_prev = fast.theta.copy(), fast._t_prev
    q = (state.q[0].copy(), state.q[1])
    q[0][1] = np.nan
    bad = TeamState(q, state.qd)
    assert fast.fast is not None and fast.fast.compute(0.001, bad) is None
    assert fast._t_prev == t_prev and np.array_equal(fast.theta, theta)
    with pytest.raises(StateError, match="q must be 7 finite values"):
        fast.compute(0.001, bad)


def test_refusals(monkeypatch: pytest.MonkeyPatch) -> None:
    """What the fast path declines: a subclass, other parameter types, no compiled kernels."""
    fast, _ = _pair("adaptive_two_panda")
    if JIT:
        assert fast.fast_path_refusal is None
    monkeypatch.setattr(fast_adaptive, "JIT", True)

    @dataclasses.dataclass(frozen=True)
    class WithIntegral(AdaptiveParams):
        ki: float = 0.0

    fast.params = WithIntegral()
    assert fast_adaptive.fast_adaptive_refusal(fast, *TYPES) == "parameters of type WithIntegral"
    assert fast.fast is None or not fast.fast.covers(fast)

    class Sub(AdaptiveController):
        pass

    sub = Sub(fast.team, fast.trajectory)
    assert sub.fast is None and sub.fast_path_refusal == "a subclass (Sub)"
    monkeypatch.setattr(fast_adaptive, "JIT", False)
    assert fast_adaptive.fast_adaptive_refusal(fast, *TYPES) == (
        "the kernels are not compiled (numba missing or COOP_QP_NO_JIT=1)"
    )
