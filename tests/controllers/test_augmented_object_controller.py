"""The augmented-object controller's compiled tick against its readable code, for every
closed-form allocator, every parameter moved from its default, a plugin's split and the
QP allocator run between the blocks; the fallback where a block declines.

Without numba (``COOP_QP_NO_JIT=1``) the same tests run: the composed tick is built anyway
and its blocks run interpreted."""

from __future__ import annotations

import dataclasses
import typing
from pathlib import Path

import numpy as np
import pytest

from coop_qp.allocators.alpha import AlphaAllocator
from coop_qp.allocators.pinv import PinvAllocator
from coop_qp.allocators.registry import make_allocator
from coop_qp.controllers import augmented_object
from coop_qp.controllers.augmented_object import (
    AugmentedObjectController,
    AugmentedObjectParams,
    FastAugmented,
)
from coop_qp.controllers.controller import ControlOutput
from coop_qp.exceptions import StateError
from coop_qp.kernels import JIT
from coop_qp.kernels.linalg import SINGULAR
from coop_qp.models.team import TeamState
from coop_qp.scenario.assembly import assemble
from coop_qp.scenario.task_file import load_scenario

DATA = Path(__file__).parents[1] / "data"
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
    return _with_fast(ctrl)


def _with_fast(ctrl: AugmentedObjectController) -> AugmentedObjectController:
    """``ctrl`` with its composed tick: built by the controller under numba, built here
    (blocks interpreted) without it."""
    if JIT:
        assert ctrl.fast_path == "augmented_object", ctrl.fast_path_refusal
    else:
        assert ctrl.fast is None and "not compiled" in (ctrl.fast_path_refusal or "")
        ctrl.fast = FastAugmented(ctrl)
    return ctrl


def _reference(ctrl: AugmentedObjectController, t: float, state: TeamState) -> ControlOutput:
    fast, ctrl.fast = ctrl.fast, None
    try:
        return ctrl.compute(t, state)
    finally:
        ctrl.fast = fast


def _assert_same(ctrl: AugmentedObjectController, t: float, state: TeamState) -> None:
    """The controller's tick ran the composed blocks (no tick fell back to the readable
    code) and equals the readable code's tick: torques, F_o, alpha, the integral."""
    assert ctrl.fast is not None and ctrl.fast.covers(ctrl)
    integral = ctrl.integral
    before = (integral.z.copy(), integral._t_prev)
    fallbacks = ctrl.reference_ticks
    out = ctrl.compute(t, state)
    assert ctrl.reference_ticks == fallbacks, "a block declined: the readable code ran"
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
    # A solver's timing and (warm-started) iteration count differ between the two calls.
    for key in (k for k in ref.info if "time" not in k and "iterations" not in k):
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


def _moved(field: dataclasses.Field) -> object:
    """A valid value of a parameter field other than its default."""
    default = field.default
    if isinstance(default, bool):
        return not default
    if isinstance(default, int | float):
        return 0.5 * default if default else 1.5
    hint = typing.get_type_hints(AugmentedObjectParams)[field.name]
    if np.ndarray in typing.get_args(hint):
        return np.array([0.05, -0.02, 0.03])[: field.metadata["length"]]
    return 700.0  # an unset gain or force, set


MOVED = {f.name: _moved(f) for f in dataclasses.fields(AugmentedObjectParams)}


@pytest.mark.parametrize("allocator", CLOSED_FORM)
@pytest.mark.parametrize("task", ["heavy_two_panda", "two_ur5_box", "three_arm_box"])
def test_fast_torques_equal_reference_random(task: str, allocator: str) -> None:
    """Random states: 7-joint Pandas, 6-joint UR5s (no null space), a three-arm team with
    dry friction; the compiled torques, F_o and alpha equal the reference's to 1e-9."""
    ctrl = _controller(task, allocator)
    assert ctrl.fast is not None and ctrl.fast.split is not None  # the allocator's own block
    rng = np.random.default_rng(11)
    for state in _random_states(ctrl, rng, 4):
        _assert_same(ctrl, float(rng.uniform(0.0, 2.0)), state)


@pytest.mark.parametrize("name", sorted(MOVED))
def test_every_parameter_moved_from_its_default(name: str) -> None:
    """Each field of AugmentedObjectParams (read from the dataclass) moved from its default:
    the compiled tick still covers the controller and gives the readable code's torques."""
    ctrl = _controller("three_arm_box", "min_torque", **{name: MOVED[name]})
    rng = np.random.default_rng(5)
    for k, state in enumerate(_random_states(ctrl, rng, 3)):
        # An integral built up by earlier ticks (three_arm_box has dry friction: it is on).
        ctrl.integral.z[:] = rng.normal(0.0, 2e-4, 6)
        _assert_same(ctrl, 0.1 + 0.2 * k, state)


def test_fast_torques_equal_reference_recorded() -> None:
    """States recorded from a closed-loop heavy-box run, and a pinv in millimetres."""
    with np.load(DATA / "qp_states.npz") as d:
        t, q, qd = d["heavy10/t"], d["heavy10/q"], d["heavy10/qd"]
    for allocator in CLOSED_FORM:
        ctrl = _controller("heavy_two_panda", allocator)
        ctrl.reset(TeamState(tuple(np.split(q[0], 2)), tuple(np.split(qd[0], 2))))
        for k in np.linspace(0, len(t) - 1, 8).astype(int):
            state = TeamState(tuple(np.split(q[k], 2)), tuple(np.split(qd[k], 2)))
            _assert_same(ctrl, float(t[k]), state)
    sc = load_scenario("heavy_two_panda")
    millimetres = AugmentedObjectController(
        assemble(sc).team, assemble(sc).trajectory, PinvAllocator(length_unit=1e-3)
    )
    state = TeamState(tuple(np.split(q[40], 2)), tuple(np.split(qd[40], 2)))
    _assert_same(_with_fast(millimetres), float(t[40]), state)


def test_qp_allocator_runs_between_the_blocks() -> None:
    """The QP allocator declares no compiled split: the compiled tick calls its allocate
    between the blocks, with the readable code's torques and QP diagnostics."""
    ctrl = _controller("two_panda_box", "qp")
    assert ctrl.fast is not None and ctrl.fast.split is None
    assert "declares no compiled split" in (ctrl.fast.split_refusal or "")
    for state in _random_states(ctrl, np.random.default_rng(3), 2):
        _assert_same(ctrl, 0.4, state)


def test_a_declining_block_fails_the_equivalence_check(monkeypatch: pytest.MonkeyPatch) -> None:
    """The equivalence check cannot pass on the readable code alone: with the law replaced
    by a block that declines every tick, the tick is counted as a fallback and the check
    fails."""
    ctrl = _controller("two_panda_box", "alpha")
    state = _random_states(ctrl, np.random.default_rng(1), 1)[0]
    monkeypatch.setattr(augmented_object, "augmented_law", lambda *args: SINGULAR)
    with pytest.raises(AssertionError, match="a block declined"):
        _assert_same(ctrl, 0.2, state)
    assert ctrl.reference_ticks == 1


def test_fallback_on_non_finite_state() -> None:
    """A NaN joint velocity: the law declines the tick and the readable code raises its
    StateError, with its message."""
    ctrl = _controller("two_panda_box", "alpha")
    state = _random_states(ctrl, np.random.default_rng(1), 1)[0]
    qd = (state.qd[0].copy(), state.qd[1])
    qd[0][2] = np.nan
    bad = TeamState(state.q, qd)
    assert ctrl.fast is not None and ctrl.fast.compute(0.1, bad) is None
    with pytest.raises(StateError, match="qd must be 7 finite values"):
        ctrl.compute(0.1, bad)


def test_refusals(monkeypatch: pytest.MonkeyPatch) -> None:
    """What the compiled tick declines, and why: a parameter no block reads, a subclass,
    an allocator subclass that overrides allocate only, no compiled kernels."""
    ctrl = _controller("two_panda_box", "alpha")
    monkeypatch.setattr(augmented_object, "JIT", True)

    @dataclasses.dataclass(frozen=True)
    class WithTerm(AugmentedObjectParams):
        new_gain: float = 0.0

    with_term = AugmentedObjectController(ctrl.team, ctrl.trajectory, AlphaAllocator(), WithTerm())
    assert with_term.fast is None and with_term.fast_path is None
    assert with_term.fast_path_refusal == "parameters ['new_gain'] are read by no block"

    class Sub(AugmentedObjectController):
        pass

    sub = Sub(ctrl.team, ctrl.trajectory, AlphaAllocator())
    assert sub.fast is None and sub.fast_path_refusal == "a subclass (Sub)"

    class Tuned(AlphaAllocator):
        def allocate(self, problem):  # type: ignore[no-untyped-def]
            return super().allocate(problem)

    tuned = AugmentedObjectController(ctrl.team, ctrl.trajectory, Tuned())
    assert tuned.fast is not None and tuned.fast.split is None
    assert tuned.fast.split_refusal == (
        "allocator 'alpha' (Tuned) overrides allocate but not compiled_split"
    )
    monkeypatch.setattr(augmented_object, "JIT", False)
    plain = AugmentedObjectController(ctrl.team, ctrl.trajectory, AlphaAllocator())
    assert plain.fast is None and plain.fast_path_refusal == (
        "the kernels are not compiled (numba missing or COOP_QP_NO_JIT=1)"
    )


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
