"""Regenerate ``qp_states.npz``: joint states recorded from closed-loop MuJoCo runs of the
QP controllers, from which ``tests/qp/test_qp_solver.py`` rebuilds a few hundred QPs.

Run from the repository root: ``python tests/data/make_qp_states.py`` (about 30 s).
Each set is one run; every ``every``-th tick after ``skip`` seconds is kept. States, not
matrices, are stored (a few kB instead of megabytes): the QPs are rebuilt by the current
code from real-run states.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from coop_qp.api import make_scene
from coop_qp.controllers.qp import QPParams
from coop_qp.models.rigid_object import InertialParameters, RigidObject, box_inertia
from coop_qp.qp.cooperative.layout import TorqueFormulation
from coop_qp.scenario.assembly import assemble
from coop_qp.scenario.task_file import Scenario, load_scenario
from coop_qp.simulation.runner import LoopSettings, run_closed_loop

# (name, task, controller, torques, mass override [kg] or 0, duration [s], skip [s], every)
SETS = [
    ("heavy10", "heavy_two_panda", "qp", "eliminated", 10.0, 1.9, 0.25, 6),
    ("heavy_minimax", "heavy_two_panda", "qp_minimax", "eliminated", 0.0, 1.9, 0.2, 8),
    ("three_arm", "three_arm_box", "qp", "eliminated", 0.0, 1.5, 0.0, 10),
    ("ur5_explicit", "two_ur5_box", "qp", "explicit", 0.0, 1.5, 0.0, 10),
]


def scenario(task: str, controller: str, torques: str, mass: float) -> Scenario:
    """The task with the controller set and, if ``mass`` > 0, a heavier object (and belief)."""
    sc = load_scenario(task)
    base = sc.controller.params if sc.controller.type == controller else QPParams()
    params = dataclasses.replace(base, torques=TorqueFormulation(torques))
    sc = dataclasses.replace(
        sc, controller=dataclasses.replace(sc.controller, type=controller, params=params)
    )
    if mass > 0:
        inertial = InertialParameters(mass, sc.object.com, box_inertia(mass, sc.object.size))
        sc = dataclasses.replace(sc, object=RigidObject(sc.object.size, inertial), belief=inertial)
    return sc


def main() -> None:
    out: dict[str, np.ndarray] = {}
    for name, task, controller, torques, mass, duration, skip, every in SETS:
        asm = assemble(scenario(task, controller, torques, mass))
        log = run_closed_loop(make_scene(asm), asm.controller, asm.q0, LoopSettings(duration))
        assert log.status == "ok", log.status
        keep = np.flatnonzero(log.t >= skip)[::every]
        out[f"{name}/meta"] = np.array([task, controller, torques, str(mass)])
        out[f"{name}/t"] = log.t[keep]
        out[f"{name}/q"] = np.hstack([q[keep] for q in log.q])
        out[f"{name}/qd"] = np.hstack([qd[keep] for qd in log.qd])
        out[f"{name}/q0"] = np.concatenate([q[0] for q in log.q])
        print(f"{name}: {keep.size} states")
    path = Path(__file__).with_name("qp_states.npz")
    np.savez_compressed(path, **out)
    print(f"wrote {path} ({path.stat().st_size / 1024:.0f} kB)")


if __name__ == "__main__":
    main()
