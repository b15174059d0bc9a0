"""The friction coefficient at which each strategy loses a contact task's grasp.

Runs the task with every pad's friction set to each value of ``--mu`` (the controllers
believe the same value) and prints the status, the largest slip and the smallest margin.
``coop-qp stress`` bisects the same field (``robots.N.grasp.friction``) once it lands.

    python benchmarks/friction_sweep.py two_panda_pads --mu 0.8,0.4,0.2,0.1 \\
        --runs qp,qp_minimax,augmented_object:qp,augmented_object:alpha
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

import coop_qp
from coop_qp.scenario.task_file import load_scenario


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("task", nargs="?", default="two_panda_pads")
    parser.add_argument("--mu", default="0.8,0.4,0.2,0.1", help="comma-separated values")
    parser.add_argument(
        "--runs", default="qp,qp_minimax,augmented_object:qp,augmented_object:alpha"
    )
    args = parser.parse_args()
    base = load_scenario(args.task)
    for run in args.runs.split(","):
        controller, _, allocator = run.partition(":")
        for mu in (float(v) for v in args.mu.split(",")):
            arms = tuple(
                dataclasses.replace(a, pad=dataclasses.replace(a.pad, friction=mu))
                if a.pad is not None
                else a
                for a in base.arms
            )
            scenario = dataclasses.replace(base, arms=arms)
            m = coop_qp.run(scenario, controller=controller, allocator=allocator or None).metrics
            x = m.extra
            print(
                f"{run:<26} mu {mu:4.2f}  {m.status[:44]:<44} slip "
                f"{x.get('slip_max_m', np.nan) * 1e3:7.3f} mm  margin "
                f"{x.get('friction_margin_min', np.nan):6.3f}  peak tau {m.peak_torque_ratio:.2f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
