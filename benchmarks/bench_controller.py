"""Time the pieces of one control tick and of one simulation step.

    python benchmarks/bench_controller.py [--repeats 2000] [--tasks two_panda_box,...]

Prints a markdown table: median and p99 over ``repeats`` calls, at the states of a real
run (the default task's, recorded first), every figure from this one process so that
ratios are taken within one run. Not a test: numbers depend on the machine.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import mujoco
import numpy as np

from coop_qp.api import make_scene, run
from coop_qp.models.rigid_object import object_terms
from coop_qp.models.team import TeamState
from coop_qp.scenario.assembly import assemble
from coop_qp.scenario.task_file import load_scenario


def timeit(fn: Callable[[], object], repeats: int) -> tuple[float, float]:
    """Median and 99th percentile [us] of ``repeats`` calls (after 50 warm-up calls)."""
    for _ in range(50):
        fn()
    samples = np.empty(repeats)
    for k in range(repeats):
        start = time.perf_counter()
        fn()
        samples[k] = time.perf_counter() - start
    return float(np.median(samples) * 1e6), float(np.percentile(samples, 99) * 1e6)


def bench_task(task: str, repeats: int) -> list[tuple[str, str, float, float]]:
    """Rows (task, what, median, p99) for one task."""
    rows: list[tuple[str, str, float, float]] = []
    recorded = run(task, duration=1.5).log  # states along a real run
    ticks = np.linspace(0, recorded.ticks - 1, 64).astype(int)
    states = [
        TeamState(tuple(q[k] for q in recorded.q), tuple(qd[k] for qd in recorded.qd))
        for k in ticks
    ]
    times = [float(recorded.t[k]) for k in ticks]
    for allocator in ("alpha", "equal", "non_squeezing"):
        controller = assemble(load_scenario(task), allocator=allocator).controller
        controller.reset(states[0])
        counter = iter(range(10**9))

        def tick(controller=controller, counter=counter) -> None:
            k = next(counter) % len(states)
            controller.compute(times[k], states[k])

        rows.append((task, f"controller tick ({allocator})", *timeit(tick, repeats)))
    a = assemble(load_scenario(task))
    team, s = a.team, states[20]
    rows.append((task, "Pinocchio terms, all arms", *timeit(lambda: team.hand_terms(s), repeats)))
    hands = team.hand_terms(s)
    point = team.object.com
    rows.append(
        (
            task,
            "effector terms at the object, all arms",
            *timeit(lambda: team.effectors_at(hands, point), repeats),
        )
    )
    obj = team.object_state(hands[0])
    rows.append(
        (
            task,
            "object terms",
            *timeit(lambda: object_terms(team.object.inertial, obj.pose, obj.twist[3:]), repeats),
        )
    )
    scene = make_scene(a)
    for i, q in enumerate(a.q0):
        scene.set_arm_state(i, q)
    rows.append(
        (task, "MuJoCo mj_step", *timeit(lambda: mujoco.mj_step(scene.model, scene.data), repeats))
    )
    rows.append((task, "weld wrench read-out", *timeit(scene.grasp_wrenches, repeats)))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2000)
    parser.add_argument("--tasks", default="two_panda_box,two_ur5_box,three_arm_box")
    args = parser.parse_args()

    rows: list[tuple[str, str, float, float]] = []
    for task in args.tasks.split(","):
        rows += bench_task(task, args.repeats)

    print("| task | what | median [us] | p99 [us] |\n|---|---|---:|---:|")
    for task, what, med, p99 in rows:
        print(f"| {task} | {what} | {med:.0f} | {p99:.0f} |")


if __name__ == "__main__":
    main()
