"""The runner's compiled per-step read-out against the readable one (scene methods and
``split_wrenches``), and the runner's choice between them."""

from __future__ import annotations

import numpy as np
import pytest

from coop_qp.api import make_scene
from coop_qp.kernels import JIT
from coop_qp.scenario.assembly import assemble
from coop_qp.scenario.task_file import load_scenario
from coop_qp.simulation import fast_readout
from coop_qp.simulation.fast_readout import StepReadout, step_readout_for
from coop_qp.simulation.runner import LoopSettings, measure_step, run_closed_loop

needs_jit = pytest.mark.skipif(not JIT, reason="numba missing or COOP_QP_NO_JIT=1")


def _close(a: np.ndarray, b: np.ndarray) -> float:
    """Largest difference relative to the larger magnitude (at least 1)."""
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))


@needs_jit
@pytest.mark.parametrize("task", ["heavy_two_panda", "three_arm_box"])
def test_readout_equals_readable_every_step(task: str) -> None:
    """Every step of a short run: wrenches, points, internal split, speed, weld residual
    of the compiled read-out equal the readable ones to 1e-12."""
    a = assemble(load_scenario(task))
    scene = make_scene(a)
    ro = StepReadout(scene)
    for i, q in enumerate(a.q0):
        scene.set_arm_state(i, q)
    scene.forward()
    rng = np.random.default_rng(3)
    for _ in range(60):
        scene.set_torques([rng.normal(0, 5, r.nv) for r in a.arms])
        scene.step()
        fast, ref = ro.read(), measure_step(scene)
        assert _close(fast.wrenches, ref.wrenches) < 1e-12
        assert _close(fast.points, ref.points) < 1e-12
        assert _close(fast.internal, ref.internal) < 1e-12
        assert abs(fast.speed - ref.speed) <= 1e-12 * max(1.0, ref.speed)
        assert abs(fast.violation - ref.violation) <= 1e-12
        assert fast.wrenches_finite and fast.state_finite


@needs_jit
def test_runner_logs_equal_with_either_readout() -> None:
    """A closed-loop run logs the same weld and internal wrenches (1e-12) with the compiled
    read-out as with the readable one."""
    logs = []
    for fast in (True, False):
        a = assemble(load_scenario("heavy_two_panda"))
        logs.append(
            run_closed_loop(make_scene(a), a.controller, a.q0, LoopSettings(0.1), fast_readout=fast)
        )
    assert logs[0].status == logs[1].status == "ok"
    assert _close(logs[0].grasp_wrenches, logs[1].grasp_wrenches) < 1e-12
    assert _close(logs[0].internal_wrenches, logs[1].internal_wrenches) < 1e-12
    assert _close(logs[0].object_pose, logs[1].object_pose) < 1e-12


@needs_jit
def test_readout_flags_non_finite_state() -> None:
    """NaN in qvel: the state is reported non-finite (the runner then stops)."""
    a = assemble(load_scenario("two_panda_box"))
    scene = make_scene(a)
    scene.forward()
    scene.data.qvel[0] = np.nan
    assert not StepReadout(scene).read().state_finite
    assert not measure_step(scene).state_finite


def test_readout_declined_without_jit(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without compiled kernels the runner gets no compiled read-out (readable path)."""
    monkeypatch.setattr(fast_readout, "JIT", False)
    a = assemble(load_scenario("two_panda_box"))
    scene = make_scene(a)
    assert fast_readout.step_readout_refusal(scene) == (
        "the kernels are not compiled (numba missing or COOP_QP_NO_JIT=1)"
    )
    assert step_readout_for(scene) is None
