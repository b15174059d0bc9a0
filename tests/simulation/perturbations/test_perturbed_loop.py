"""The perturbed run as a whole: a zero table is the ideal run bit for bit, a seed reproduces
a perturbed run exactly (in this process, a fresh one and a worker), the drawn world is in
the log and ``--json``, and every strategy of a comparison sees the same draws."""

from __future__ import annotations

import concurrent.futures as cf
import json
import multiprocessing
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

import coop_qp
from coop_qp.controllers.augmented_object import FastAugmented
from coop_qp.exceptions import RunLogError
from coop_qp.scenario.task_file import find_task
from coop_qp.simulation.log import RunLog
from coop_qp.studies.compare import compare
from coop_qp.studies.sweep import RunSpec, execute
from coop_qp.visualization.animation import log_commands
from coop_qp.visualization.replay import render_html

pytestmark = pytest.mark.slow

WORLD = {
    "seed": 4,
    "object_mass_error": 0.1,
    "object_com_error_m": 0.005,
    "link_mass_error": 0.05,
    "joint_position_noise": 2e-5,
    "wrench_force_noise": 0.2,
    "latency_ticks": 2,
    "torque_bandwidth_hz": 200.0,
    "torque_noise": 0.002,
    "pushes": [{"at_s": 0.1, "duration_s": 0.05, "force_N": [8.0, 0.0, 0.0]}],
}
TIMING = ("tick_time_median_us", "tick_time_p99_us")


def _toml(value: object) -> str:
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return repr(value)


def _task(tmp_path: Path, table: dict | None) -> tuple[Path, dict]:
    """The default task, 0.3 s long, with ``table`` as its [perturbations]."""
    text = find_task("two_panda_box").read_text().replace("duration = 3.0", "duration = 0.3")
    if table is not None:
        text += "\n[perturbations]\n"
        text += "".join(f"{k} = {_toml(v)}\n" for k, v in table.items() if k != "pushes")
        for push in table.get("pushes", []):
            text += "[[perturbations.pushes]]\n"
            text += "".join(f"{k} = {_toml(v)}\n" for k, v in push.items())
    path = tmp_path / "task.toml"
    path.write_text(text)
    data = tomllib.loads(text)
    assert data["duration"] == 0.3 and data.get("perturbations", {}) == (table or {})
    return path, data


def _metrics(result: coop_qp.RunResult) -> dict:
    return {k: v for k, v in result.metrics.to_dict().items() if k not in TIMING}


def _arrays(log: RunLog) -> dict[str, np.ndarray]:
    out = {
        "t": log.t,
        "object_pose": log.object_pose,
        "desired_pose": log.desired_pose,
        "grasp_wrenches": log.grasp_wrenches,
        "internal_wrenches": log.internal_wrenches,
    }
    for i in range(len(log.q)):
        out |= {f"q{i}": log.q[i], f"qd{i}": log.qd[i], f"tau{i}": log.tau[i]}
    return out | {f"extra_{k}": v for k, v in log.extra.items()}


def test_zero_table_is_the_ideal_run_bit_for_bit(tmp_path):
    """A task with an explicit all-zero [perturbations] table (another seed, control period 1)
    gives every metric and every logged array of the task without one, exactly."""
    zero = {"seed": 9, "latency_ticks": 0, "control_period_ticks": 1, "torque_noise": 0.0}
    ideal = coop_qp.run(_task(tmp_path, None)[0])
    zeroed = coop_qp.run(_task(tmp_path, zero)[0])
    assert _metrics(ideal) == _metrics(zeroed)
    a, b = _arrays(ideal.log), _arrays(zeroed.log)
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    assert zeroed.log.perturbations == {} and zeroed.to_dict()["perturbations"] == {}


def test_seed_reproduces_a_perturbed_run(tmp_path, monkeypatch):
    """The same seed gives every metric again in this process, in a fresh process and in a
    worker process; another seed changes them; the compiled tick ran on every step."""
    calls = {"fast": 0}
    original = FastAugmented.compute

    def counting(self, t, state):
        out = original(self, t, state)
        calls["fast"] += out is not None
        return out

    monkeypatch.setattr(FastAugmented, "compute", counting)
    path, data = _task(tmp_path, WORLD)
    first = coop_qp.run(path)
    assert first.metrics.status == "ok"
    assert calls["fast"] == first.log.ticks  # the fast path runs in a perturbed loop too
    again = coop_qp.run(path)
    assert _metrics(again) == _metrics(first)
    other = coop_qp.run(path, seed=5)
    assert other.metrics.position_error_max_m != first.metrics.position_error_max_m
    assert other.log.perturbations["drawn"] != first.log.perturbations["drawn"]

    code = (
        "import json, sys, coop_qp; r = coop_qp.run(sys.argv[1]); "
        "print(json.dumps(r.metrics.to_dict()))"
    )
    fresh = json.loads(
        subprocess.run(
            [sys.executable, "-c", code, str(path)], capture_output=True, text=True, check=True
        ).stdout
    )
    assert {k: v for k, v in fresh.items() if k not in TIMING} == json.loads(
        json.dumps(_metrics(first))
    )
    spec = RunSpec(data, str(path), "", 0.0, None, None, strategy="alpha", seed=4)
    with cf.ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        record = json.loads(json.dumps(pool.submit(execute, spec).result()))
    for k, v in json.loads(json.dumps(_metrics(first))).items():
        assert record[k] == v, k
    assert record["perturbations"]["seed"] == 4
    assert RunSpec(data, str(path), "", 0.0, None, None, seed=5).key != spec.key


def test_the_drawn_world_is_logged_and_round_trips(tmp_path):
    """The log holds the parameters, the seed, the drawn belief, link factors and push
    impulse (F T), the applied torques and the push series; save/load keeps them; a
    malformed header is refused."""
    result = coop_qp.run(_task(tmp_path, WORLD)[0], duration=0.2)
    p = result.log.perturbations
    assert p["seed"] == 4 and p["params"]["latency_ticks"] == 2
    assert p["drawn"]["belief"]["nominal_mass"] == 2.0 and p["drawn"]["belief"]["mass"] != 2.0
    assert len(p["drawn"]["link_mass_factors"]) == 20
    np.testing.assert_allclose(p["drawn"]["pushes"][0]["impulse_Ns"], [0.4, 0.0, 0.0])
    force = result.log.extra["push_force_N"]
    assert np.sum(force[:, 0]) * 1e-3 == pytest.approx(0.4)
    assert result.to_dict()["perturbations"]["seed"] == 4
    saved = result.log.save(tmp_path / "run.npz")
    loaded = RunLog.load(saved)
    assert loaded.perturbations == json.loads(json.dumps(p))
    np.testing.assert_array_equal(
        loaded.extra["perturbation_applied_torque"], result.log.extra["perturbation_applied_torque"]
    )
    result.log.perturbations = {"seed": "four"}
    result.log.save(tmp_path / "bad.npz")
    with pytest.raises(RunLogError, match="its 'perturbations' header lacks 'params'"):
        RunLog.load(tmp_path / "bad.npz")
    assert "a push on the object" in render_html(loaded)
    scene, frames, _ = log_commands(loaded)
    pushed = [s for s in frames.states if s.push is not None]
    assert scene.show_push and pushed  # the push is drawn in the frames while it acts
    np.testing.assert_allclose(pushed[0].push[1], [8.0, 0.0, 0.0])
    group = scene.frame(pushed[0]).transforms[scene.push_path]
    tip = group[:3, 3] + group[:3, :3] @ [0.0, 8.0 / scene.style.newtons_per_metre, 0.0]
    np.testing.assert_allclose(tip, pushed[0].push[0], atol=1e-12)  # the arrow ends at it


def test_every_strategy_of_a_comparison_sees_the_same_draws(tmp_path):
    """compare with a seed: every allocator's run records the same drawn belief, link
    factors and seed."""
    path, _ = _task(tmp_path, WORLD)
    result = compare(path, allocators=["alpha", "equal"], duration=0.05, seed=12)
    drawn = [r["perturbations"]["drawn"] for r in result.rows]
    assert drawn[0] == drawn[1] and all(r["perturbations"]["seed"] == 12 for r in result.rows)


class _Window:
    def __init__(self) -> None:
        self.sent: list[dict] = []

    def send(self, command) -> None:  # type: ignore[no-untyped-def]
        self.sent.append(command.lower())


class _Visualizer:
    def __init__(self) -> None:
        self.window = _Window()

    def url(self) -> str:
        return "http://127.0.0.1:7000/static/"


def test_live_viewer_draws_the_push(tmp_path):
    """The live viewer of a run with a push builds the push arrow and moves it while the push
    acts (the runner hands it the push before each tick)."""
    from coop_qp.visualization import LiveViewer

    viewer = LiveViewer(_Visualizer(), realtime_factor=None, max_rate=1000.0)
    coop_qp.run(_task(tmp_path, WORLD)[0], duration=0.16, observers=[viewer])
    sent = viewer.visualizer.window.sent
    push = viewer.scene.push_path
    assert any(c["type"] == "set_object" and c["path"] == f"{push}/shaft" for c in sent)
    moved = [c for c in sent if c["type"] == "set_transform" and c["path"] == f"{push}/shaft"]
    lengths = {round(float(np.asarray(c["matrix"]).reshape(4, 4).T[1, 1]), 6) for c in moved}
    assert len(lengths) >= 2  # no push (a point) and the 8 N push
