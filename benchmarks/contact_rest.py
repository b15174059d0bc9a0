"""Friction pads at rest: penetration, force noise and MuJoCo's pad wrenches against the QP's.

Runs a contact task for its first ``--duration`` seconds (before its motion starts, after the
runner's settling) and prints, per pad: the deepest penetration, the normal force's mean and
standard deviation over the ticks, and the largest gap between the wrench MuJoCo measured and
the wrench the QP planned for that tick.

    python benchmarks/contact_rest.py two_panda_pads --duration 0.5
"""

from __future__ import annotations

import argparse

import numpy as np

import coop_qp


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("task", nargs="?", default="two_panda_pads")
    parser.add_argument("--duration", type=float, default=0.5, help="[s] at rest")
    parser.add_argument("--controller", default="qp")
    args = parser.parse_args()
    result = coop_qp.run(args.task, controller=args.controller, duration=args.duration)
    log = result.log
    print(f"{args.task}, {args.controller}: status {log.status}, {log.ticks} ticks")
    planned = log.extra.get("qp_grasp_wrenches")
    for i, arm in enumerate(log.arms):
        fn = log.extra["contact_normal_force"][:, i]
        depth = np.nanmax(log.extra["contact_penetration"][:, i])
        line = (
            f"  {arm.name:<8} penetration max {depth * 1e6:7.3f} um   normal force "
            f"{np.mean(fn):7.3f} N +- {np.std(fn):.2e} N (std)"
        )
        if planned is not None:
            gap = np.abs(log.grasp_wrenches[:, i] - planned[:, i])
            line += (
                f"   |measured - planned| max {np.max(gap[:, :3]):.2e} N, "
                f"{np.max(gap[:, 3:]):.2e} N m"
            )
        print(line)


if __name__ == "__main__":
    main()
