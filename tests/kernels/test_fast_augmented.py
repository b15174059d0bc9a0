"""The augmented-object controller's compiled tick against its readable reference code,
for every closed-form allocator, and the fallback where the fast path does not apply."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from coop_qp.allocators.alpha import AlphaAllocator
from coop_qp.allocators.pinv import PinvAllocator
from coop_qp.allocators.registry import make_allocator
from coop_qp.controllers import fast_augmented
from coop_qp.controllers.augmented_object import AugmentedObjectController, AugmentedObjectParams
from coop_qp.controllers.controller import ControlOutput
from coop_qp.exceptions import StateError
from coop_qp.kernels import JIT
from coop_qp.kernels.augmented import augmented_tick
from coop_qp.models.team import TeamState
from coop_qp.scenario.assembly import assemble
from coop_qp.scenario.task_file import load_scenario

DATA = Path(__file__).parents[1] / "data"
needs_jit = pytest.mark.skipif(not JIT, reason="numba missing or COOP_QP_NO_JIT=1")
TYPES = (AugmentedObjectController, AugmentedObjectParams)
CLOSED_FORM = ("alpha", "equal", "non_squeezing", "min_torque", "pinv", "alpha_load")


def _controller(task: str, allocator: str, **params: object) -> AugmentedObjectController:
    sc = load_scenario(task)
    base = sc.controller.params
    p = AugmentedObjectParams(
        **{
            f.name: getattr(base, f.name)
            for f in dataclasses.fields(AugmentedObjectParams)
            if hasattr(base, f.name)
        }
    )
    p = dataclasses.replace(p, **params)
    ctl = dataclasses.replace(sc.controller, type="augmented_object", allocator=allocator, params=p)
    ctrl = assemble(dataclasses.replace(sc, controller=ctl)).controller
    assert isinstance(ctrl, AugmentedObjectController)
    return ctrl


def _reference(ctrl: AugmentedObjectController, t: float, state: TeamState) -> ControlOutput:
    fast, ctrl.fast = ctrl.fast, None
    try:
        return ctrl.compute(t, state)
    finally:
        ctrl.fast = fast


def _assert_same(ctrl: AugmentedObjectController, t: float, state: TeamState) -> None:
    assert ctrl.fast is not None, ctrl.fast_path_refusal
    integral = ctrl.integral
    before = (integral.z.copy(), integral._t_prev)
    out = ctrl.fast.compute(t, state)
    assert out is not None
    after = integral.z.copy()
    integral.z[:], integral._t_prev = before[0], before[1]
    ref = _reference(ctrl, t, state)
    # The integral is updated alike (error, anti-windup clamp, reset on saturation).
    np.testing.assert_allclose(after, integral.z, rtol=0, atol=1e-12)
    scale = max(1.0, max(float(np.max(np.abs(x))) for x in ref.torques))
    for a, b in zip(out.torques, ref.torques, strict=True):
        assert a.shape == b.shape
        assert np.max(np.abs(a - b)) <= 1e-9 * scale
    assert out.info.keys() == ref.info.keys()
    for key in ref.info:
        r = np.asarray(ref.info[key])
        assert np.max(np.abs(np.asarray(out.info[key]) - r)) <= 1e-9 * max(1.0, np.max(np.abs(r)))


def _random_states(ctrl: AugmentedObjectController, rng: np.random.Generator, n: int) -> list:
    arms = ctrl.team.arms
    return [
        TeamState(
            tuple(a.home + rng.normal(0, 0.1, a.nv) for a in arms),
            tuple(rng.normal(0, 0.5, a.nv) for a in arms),
        )
        for _ in range(n)
    ]


@needs_jit
@pytest.mark.parametrize("allocator", CLOSED_FORM)
@pytest.mark.parametrize("task", ["heavy_two_panda", "two_ur5_box", "three_arm_box"])
def test_fast_torques_equal_reference_random(task: str, allocator: str) -> None:
    """Random states: 7-joint Pandas, 6-joint UR5s (no null space), a three-arm team with
    dry friction; the compiled torques, F_o and alpha equal the reference's to 1e-9."""
    ctrl = _controller(task, allocator)
    rng = np.random.default_rng(11)
    for state in _random_states(ctrl, rng, 6):
        _assert_same(ctrl, float(rng.uniform(0.0, 2.0)), state)


@needs_jit
@pytest.mark.parametrize(
    "params",
    [
        {"pool_arm_gravity": True},
        {"friction_compensation": False},
        {"operational_point": np.array([0.05, -0.02, 0.03]), "posture_gain": 5.0},
        {"null_damping": 0.0, "kp": 100.0, "kd_rot": 10.0},
        {"ki": 3000.0, "ki_rot": 500.0, "integral_max": 0.5},
    ],
)
@pytest.mark.parametrize("allocator", ["alpha", "non_squeezing", "min_torque"])
def test_fast_torques_equal_reference_options(params: dict, allocator: str) -> None:
    """The controller's options toggled (pooled gravity, no friction compensation, another
    operational point, other gains): the same torques to 1e-9."""
    ctrl = _controller("three_arm_box", allocator, **params)
    rng = np.random.default_rng(5)
    for k, state in enumerate(_random_states(ctrl, rng, 4)):
        # An integral built up by earlier ticks (three_arm_box has dry friction: it is on).
        ctrl.integral.z[:] = rng.normal(0.0, 2e-4, 6)
        _assert_same(ctrl, 0.1 + 0.2 * k, state)


@needs_jit
def test_fast_torques_equal_reference_recorded() -> None:
    """States recorded from a closed-loop heavy-box run, and a pinv in millimetres."""
    with np.load(DATA / "qp_states.npz") as d:
        t, q, qd = d["heavy10/t"], d["heavy10/q"], d["heavy10/qd"]
    for allocator in CLOSED_FORM:
        ctrl = _controller("heavy_two_panda", allocator)
        ctrl.reset(TeamState(tuple(np.split(q[0], 2)), tuple(np.split(qd[0], 2))))
        for k in np.linspace(0, len(t) - 1, 15).astype(int):
            state = TeamState(tuple(np.split(q[k], 2)), tuple(np.split(qd[k], 2)))
            _assert_same(ctrl, float(t[k]), state)
    ctrl = _controller("heavy_two_panda", "pinv")
    ctrl.allocator = PinvAllocator(length_unit=1e-3)
    ctrl.fast, ctrl.fast_path_refusal = fast_augmented.fast_augmented_path(
        ctrl, AugmentedObjectController, AugmentedObjectParams
    )
    _assert_same(
        ctrl, float(t[40]), TeamState(tuple(np.split(q[40], 2)), tuple(np.split(qd[40], 2)))
    )


@needs_jit
def test_interpreted_kernel_equals_compiled() -> None:
    """The kernel run as plain Python gives the compiled kernel's torques."""
    ctrl = _controller("two_panda_box", "min_torque")
    assert ctrl.fast is not None
    state = _random_states(ctrl, np.random.default_rng(2), 1)[0]
    out = ctrl.fast.compute(0.7, state)
    assert out is not None
    captured: dict[str, tuple] = {}

    def spy(*args: object) -> int:
        captured["args"] = args
        return int(augmented_tick(*args))

    orig = fast_augmented.augmented_tick
    fast_augmented.augmented_tick = spy  # type: ignore[assignment]
    try:
        ctrl.fast.compute(0.7, state)
    finally:
        fast_augmented.augmented_tick = orig
    args = list(captured["args"])
    tau = np.zeros_like(args[-4])
    args[-4] = tau
    assert augmented_tick.py_func(*args) == 0
    for i, x in enumerate(out.torques):
        np.testing.assert_allclose(tau[i, : x.size], x, rtol=0, atol=1e-10)


@needs_jit
def test_fallback_on_non_finite_state() -> None:
    """A NaN joint velocity: the fast path declines the tick and the reference raises its
    StateError, with the reference's message."""
    ctrl = _controller("two_panda_box", "alpha")
    state = _random_states(ctrl, np.random.default_rng(1), 1)[0]
    qd = (state.qd[0].copy(), state.qd[1])
    qd[0][2] = np.nan
    bad = TeamState(state.q, qd)
    assert ctrl.fast is not None and ctrl.fast.compute(0.1, bad) is None
    with pytest.raises(StateError, match="qd must be 7 finite values"):
        ctrl.compute(0.1, bad)


def test_refusals(monkeypatch: pytest.MonkeyPatch) -> None:
    """What the fast path declines, and why: a QP allocator, an allocator with an unknown
    option, unknown parameters, a subclass, no compiled kernels."""
    if JIT:
        assert _controller("two_panda_box", "alpha").fast_path_refusal is None
    assert _controller("two_panda_box", "qp").fast is None
    assert _controller("two_panda_box", "qp").fast_path_refusal in (
        "allocator 'qp' (QPAllocator)",
        "the kernels are not compiled (numba missing or COOP_QP_NO_JIT=1)",
    )
    monkeypatch.setattr(fast_augmented, "JIT", True)
    ctrl = _controller("two_panda_box", "alpha")

    class Tuned(AlphaAllocator):
        pass

    ctrl.allocator = Tuned()
    assert fast_augmented.fast_augmented_refusal(ctrl, *TYPES) == "allocator 'alpha' (Tuned)"
    ctrl.allocator = make_allocator("alpha")
    ctrl.allocator.margin = 0.1  # type: ignore[attr-defined]
    assert fast_augmented.fast_augmented_refusal(ctrl, *TYPES) == (
        "allocator options ['margin'] are not covered"
    )
    ctrl.allocator = AlphaAllocator()

    @dataclasses.dataclass(frozen=True)
    class WithSqueeze(AugmentedObjectParams):
        squeeze: float = 0.0

    ctrl.params = WithSqueeze()
    assert fast_augmented.fast_augmented_refusal(ctrl, *TYPES) == "parameters of type WithSqueeze"

    class Sub(AugmentedObjectController):
        pass

    sub = Sub(ctrl.team, ctrl.trajectory, AlphaAllocator())
    assert sub.fast is None and sub.fast_path_refusal == "a subclass (Sub)"
    monkeypatch.setattr(fast_augmented, "JIT", False)
    assert fast_augmented.fast_augmented_refusal(ctrl, *TYPES) == (
        "the kernels are not compiled (numba missing or COOP_QP_NO_JIT=1)"
    )


@needs_jit
def test_replaced_allocator_runs_reference() -> None:
    """An allocator swapped after construction is not silently computed by the old fast
    path: the tick equals the reference with the new allocator."""
    ctrl = _controller("two_panda_box", "alpha")
    state = _random_states(ctrl, np.random.default_rng(4), 1)[0]
    ctrl.allocator = make_allocator("equal")
    assert ctrl.fast is not None and not ctrl.fast.covers(ctrl)
    out = ctrl.compute(0.3, state)
    ref = _reference(ctrl, 0.3, state)
    for a, b in zip(out.torques, ref.torques, strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(out.info["alpha"], np.full(2, 0.5))
