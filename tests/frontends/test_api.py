"""The Python API (``coop_qp.run``, ``compare``, ``stress``, ``sweep``): overrides reach the
simulation and the provenance, and the API runs from a plain script and ``python -c``."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import pytest

import coop_qp
from coop_qp.api import make_scene
from coop_qp.exceptions import OptionError
from coop_qp.scenario.task_file import parse_scenario, read_task_data
from coop_qp.studies.stress import stress
from coop_qp.studies.sweep import RunSpec, run_sweep

ROOT = Path(__file__).resolve().parents[2]


def test_run_overrides_reach_mujoco_and_the_provenance():
    """overrides={...} change the simulated task (MuJoCo's box mass) and are recorded."""
    result = coop_qp.run(
        "two_panda_box",
        duration=0.02,
        overrides={"object.mass": 2.5, "controller.allocator": "equal"},
    )
    scene = make_scene(result.assembly)
    assert scene.model.body_mass[scene.object_body] == pytest.approx(2.5)
    assert result.metrics.allocator == "equal"
    assert result.log.provenance["overrides"] == {
        "object.mass": 2.5,
        "controller.allocator": "equal",
    }
    assert coop_qp.run("two_panda_box", duration=0.02).log.provenance["overrides"] == {}


def test_overrides_on_a_scenario_without_a_file_are_refused():
    """A Scenario built in memory has no file to apply overrides to: the error says what to do."""
    path = ROOT / "tasks" / "two_panda_box.toml"
    sc = parse_scenario(read_task_data(path))
    with pytest.raises(OptionError, match="was not read from a file; give the task by name"):
        coop_qp.run(sc, overrides={"object.mass": 3.0})


def _record(spec: RunSpec) -> dict[str, Any]:
    """A stand-in run: the value the worker's task has, read back from the parsed scenario."""
    sc = spec.scenario()
    ok = sc.object.inertial.mass <= 3.0
    return {
        "store_key": spec.key,
        "status": "ok" if ok else "saturated",
        "time": sc.trajectory.time,
        "overrides": dict(spec.overrides),
    }


def test_stress_and_sweep_vary_the_task_with_its_overrides(tmp_path):
    """The varied field is set over the overridden task, and each run record names the
    overrides; an override changes the store key (a different task)."""
    over = {"trajectory.time": 1.5}
    found = stress(
        "two_panda_box",
        "object.mass",
        1.0,
        5.0,
        tmp_path / "s.jsonl",
        allocators=["alpha"],
        grid=3,
        workers=1,
        progress=False,
        run_fn=_record,
        overrides=over,
    )
    assert found.limits == {"alpha": 3.0}
    assert all(r["time"] == 1.5 and r["overrides"] == over for r in found.runs)
    swept = run_sweep(
        "two_panda_box",
        "object.mass",
        [2.0],
        tmp_path / "w.jsonl",
        progress=False,
        run_fn=_record,
        overrides=over,
    )
    plain = run_sweep(
        "two_panda_box",
        "object.mass",
        [2.0],
        tmp_path / "w.jsonl",
        progress=False,
        run_fn=_record,
    )
    assert swept.records[0]["time"] == 1.5 and plain.records[0]["time"] == 2.0
    assert swept.records[0]["store_key"] != plain.records[0]["store_key"]


SCRIPT = """
import coop_qp

found = coop_qp.stress(
    "two_panda_box", "object.mass", 1.0, 2.0, "runs.jsonl", allocators=["alpha"], grid=2,
    duration=0.01, workers=2, progress=False, overrides={"trajectory.time": 1.5},
)
print("limits", found.limits, "new", found.new)
"""


def _fresh_python(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    return subprocess.run(
        [sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=600
    )


@pytest.mark.slow
@pytest.mark.parametrize("how", ["script", "-c"])
def test_worker_processes_run_from_a_script_without_a_main_guard(tmp_path, how):
    """A plain script (no ``if __name__ == "__main__":``) and ``python -c`` run a stress
    search on two worker processes: the workers do not re-run the script."""
    if how == "script":
        script = tmp_path / "study.py"
        script.write_text(textwrap.dedent(SCRIPT))
        done = _fresh_python([str(script)], tmp_path)
    else:
        done = _fresh_python(["-c", SCRIPT], tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.strip() == "limits {'alpha': 2.0} new 2"
    assert "bootstrapping" not in done.stderr


@pytest.mark.slow
def test_worker_processes_run_from_a_notebook(tmp_path):
    """The same stress search in a notebook cell, executed headless by nbclient."""
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    nb = nbformat.v4.new_notebook()
    nb.cells = [
        nbformat.v4.new_code_cell(f"import sys\nsys.path.insert(0, {str(ROOT)!r})\n{SCRIPT}")
    ]
    nbclient.NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    ).execute()
    text = "".join(o.get("text", "") for o in nb.cells[0].outputs)
    assert text.strip() == "limits {'alpha': 2.0} new 2"


def _in_main(spec: RunSpec) -> dict[str, Any]:
    return {}


def test_a_run_function_of_the_script_is_refused_for_worker_processes(tmp_path, monkeypatch):
    """Worker processes do not import the script, so a run_fn defined there is refused
    before anything runs, with the fix."""
    monkeypatch.setattr(_in_main, "__module__", "__main__")
    with pytest.raises(OptionError, match=r"defined in the script \(__main__\).*workers=1"):
        run_sweep(
            "two_panda_box",
            "object.mass",
            [2.0, 3.0],
            tmp_path / "w.jsonl",
            workers=2,
            progress=False,
            run_fn=_in_main,
        )


def _everything(result: coop_qp.RunResult) -> tuple[Any, ...]:
    """A run's metrics, its drawn world and every logged series (but the timings)."""
    import numpy as np

    log = result.log
    metrics = {k: v for k, v in result.metrics.to_dict().items() if "time" not in k}
    series = [log.t, *log.q, *log.qd, *log.tau, log.object_pose, log.desired_pose]
    series += [log.grasp_wrenches, log.internal_wrenches]
    series += [np.asarray(v) for k, v in sorted(log.extra.items()) if "time" not in k]
    return metrics, log.perturbations, log.status, series


PAD_WORLD = {
    "perturbations.seed": 0,
    "perturbations.link_mass_error": 0.1,
    "perturbations.object_mass_error": 0.1,
    "perturbations.torque_noise": 0.002,
}


@pytest.mark.parametrize(
    ("task", "overrides", "duration"),
    [("perturbed_two_panda", None, 0.6), ("two_panda_pads", PAD_WORLD, 0.1)],
)
def test_a_reused_scene_runs_bit_for_bit_as_a_new_one(monkeypatch, task, overrides, duration):
    """A run on a scene that ran another draw before (link masses scaled, a push applied,
    pads pressed on a fixture) logs the same metrics, world and series, bit for bit, as the
    same seed on a scene built for it; the scene is built once."""
    import threading

    import numpy as np

    from coop_qp import api

    monkeypatch.setattr(api, "_SCENES", threading.local())
    built = []
    monkeypatch.setattr(api, "make_scene", lambda a: built.append(1) or make_scene(a))
    kw = {"duration": duration, "overrides": overrides}
    fresh = coop_qp.run(task, seed=7, **kw)
    other = coop_qp.run(task, seed=8, **kw)
    again = coop_qp.run(task, seed=7, **kw)
    assert len(built) == 1
    assert other.log.perturbations != fresh.log.perturbations  # another world ran between
    m1, p1, s1, x1 = _everything(fresh)
    m2, p2, s2, x2 = _everything(again)
    assert (m1, p1, s1) == (m2, p2, s2)
    assert len(x1) == len(x2)
    assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip(x1, x2, strict=True))
