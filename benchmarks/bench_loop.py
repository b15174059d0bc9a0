"""The closed loop against its floor, in one run: how much the runner costs beside MuJoCo.

    python benchmarks/bench_loop.py [--task two_panda_box] [--duration 1.0] [--rounds 5]
                                    [--strategies qp,augmented_object/alpha] [--json PATH]

Per strategy, in ``--rounds`` interleaved rounds (loop of strategy 1, floor of strategy 1,
loop of strategy 2, ...; load from elsewhere on the machine falls on every row alike):

* ``loop``: :func:`~coop_qp.simulation.runner.run_closed_loop` for ``--duration`` s, the
  project's closed loop as every run executes it (read-out, controller, perturbation hooks,
  recorder, divergence checks), its wall time per tick; the scene and the controller are
  built before the clock starts (their cost is a run's fixed cost, not the loop's);
* ``floor``: what no implementation of the loop can avoid, timed on the same ticks: one
  ``mj_step`` (a fresh scene replaying the loop's torques), the Pinocchio calls of all arms
  at the loop's states (``bench_tick.pinocchio_calls``: terms and hand-frame kinematics),
  plus, for a QP controller, the solver's own call (timed inside the loop's ticks,
  ``bench_tick.SolveTimer``);
* ``floor / loop``: the fraction of the loop's time that is the floor (1: the loop costs
  nothing beside it); ``controller_us`` and ``runner_us``: the loop's time in
  ``controller.compute`` and outside it (read-out, recorder, checks, MuJoCo's step).

The figures are medians over the rounds. Not a test: numbers depend on the machine; run it
on a quiet one and give the load average with them.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_tick import SolveTimer, pinocchio_calls  # noqa: E402

from coop_qp.api import make_scene  # noqa: E402
from coop_qp.controllers.registry import controller_entry  # noqa: E402
from coop_qp.models.team import TeamState  # noqa: E402
from coop_qp.scenario.assembly import assemble  # noqa: E402
from coop_qp.scenario.task_file import Scenario, load_scenario  # noqa: E402
from coop_qp.simulation.log import RunLog  # noqa: E402
from coop_qp.simulation.runner import LoopSettings, run_closed_loop  # noqa: E402


def _strategy(text: str) -> tuple[str, str | None]:
    controller, _, allocator = text.partition("/")
    return controller, allocator or None


def loop_round(
    sc: Scenario, controller: str, allocator: str | None, duration: float
) -> tuple[dict[str, float], RunLog]:
    """One closed-loop run: its wall time per tick, split into controller and the rest."""
    assembly = assemble(sc, controller, allocator)
    scene = make_scene(assembly)
    timer = SolveTimer() if controller_entry(controller).name.startswith("qp") else None
    settings = LoopSettings(duration=duration)
    start = time.perf_counter()
    if timer is not None:
        with timer:
            log = run_closed_loop(scene, assembly.controller, assembly.q0, settings)
    else:
        log = run_closed_loop(scene, assembly.controller, assembly.q0, settings)
    wall = time.perf_counter() - start
    ticks = log.t.size
    if log.status != "ok" or ticks == 0:
        raise SystemExit(f"{controller}/{allocator}: the loop ended with {log.status!r}")
    ctrl = float(np.sum(log.tick_time))
    return {
        "loop_us": 1e6 * wall / ticks,
        "controller_us": 1e6 * ctrl / ticks,
        "runner_us": 1e6 * (wall - ctrl) / ticks,
        "solver_us": 1e6 * (timer.seconds if timer is not None else 0.0) / ticks,
    }, log


def floor_round(sc: Scenario, log: RunLog, pin_calls: Any) -> dict[str, float]:
    """The loop's ticks again, with nothing but ``mj_step`` and the Pinocchio calls."""
    assembly = assemble(sc)
    scene = make_scene(assembly)
    for i, q in enumerate(assembly.q0):
        scene.set_arm_state(i, q)
    scene.forward()
    ticks = log.t.size
    step = np.empty(ticks)
    pin_s = np.empty(ticks)
    ids = scene.arm_actuators
    for k in range(ticks):
        for i, a in enumerate(ids):
            scene.data.ctrl[a] = log.tau[i][k]
        t0 = time.perf_counter()
        scene.step()
        t1 = time.perf_counter()
        state = TeamState(q=tuple(q[k] for q in log.q), qd=tuple(qd[k] for qd in log.qd))
        t2 = time.perf_counter()
        pin_calls(log.t[k], state)
        t3 = time.perf_counter()
        step[k], pin_s[k] = t1 - t0, t3 - t2
    return {"step_us": 1e6 * float(step.mean()), "pinocchio_us": 1e6 * float(pin_s.mean())}


def bench(task: str, strategies: list[str], duration: float, rounds: int) -> list[dict[str, Any]]:
    sc = load_scenario(task)
    pin_calls = pinocchio_calls(sc)
    samples: dict[str, list[dict[str, float]]] = {s: [] for s in strategies}
    for s in strategies:  # warm up: the kernels are loaded, the caches filled
        loop_round(sc, *_strategy(s), min(duration, 0.2))
    for _ in range(rounds):
        for s in strategies:
            loop, log = loop_round(sc, *_strategy(s), duration)
            floor = floor_round(sc, log, pin_calls)
            floor["floor_us"] = floor["step_us"] + floor["pinocchio_us"] + loop["solver_us"]
            samples[s].append(
                {**loop, **floor, "floor_over_loop": floor["floor_us"] / loop["loop_us"]}
            )
    rows = []
    for s in strategies:
        keys = samples[s][0].keys()
        row: dict[str, Any] = {"strategy": s, "task": task, "duration_s": duration}
        row.update({k: float(np.median([x[k] for x in samples[s]])) for k in keys})
        row["loop_realtime_x"] = 1e6 * sc.dt / row["loop_us"]
        row["floor_realtime_x"] = 1e6 * sc.dt / row["floor_us"]
        rows.append(row)
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--task", default="two_panda_box")
    p.add_argument("--strategies", default="qp,augmented_object/alpha")
    p.add_argument("--duration", type=float, default=1.0, help="[s] per round")
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--json", default=None, help="write the rows here")
    a = p.parse_args()
    rows = bench(a.task, a.strategies.split(","), a.duration, a.rounds)
    load = os.getloadavg()
    print(f"task {a.task}, {a.rounds} rounds of {a.duration:g} s, load average "
          f"{load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")  # fmt: skip
    print("| strategy | loop [us/tick] | controller | runner | floor [us] | mj_step | "
          "Pinocchio | solver | floor/loop | loop x real time | floor x real time |")  # fmt: skip
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(
            f"| {r['strategy']} | {r['loop_us']:.0f} | {r['controller_us']:.0f} | "
            f"{r['runner_us']:.0f} | {r['floor_us']:.0f} | {r['step_us']:.0f} | "
            f"{r['pinocchio_us']:.0f} | {r['solver_us']:.0f} | {100 * r['floor_over_loop']:.0f} % | "
            f"{r['loop_realtime_x']:.1f} | {r['floor_realtime_x']:.1f} |"
        )
    if a.json:
        out = {"load_average": load, "rows": rows}
        Path(a.json).write_text(json.dumps(out, indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
