"""The ``coop-qp`` command line.

coop-qp run [TASK] [--controller NAME] [--allocator NAME] [--json PATH] [--save RUN.npz]
            [--plot DIR] [--html OUT.html] [--view] [--duration S]
coop-qp compare [TASK] [--allocators a,b] [--controllers c,d] [--json PATH]
coop-qp replay RUN.npz --html OUT.html
coop-qp robots [--check FILE] | tasks
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from coop_qp.exceptions import CoopQPError
from coop_qp.metrics import json_default


def write_json(path: Path, data: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2, default=json_default) + "\n")


def _cmd_run(args: argparse.Namespace) -> int:
    from coop_qp.api import run
    from coop_qp.metrics import format_summary
    from coop_qp.simulation.observer import RunObserver

    observers: list[RunObserver] = []
    viewer = None
    if args.view:
        from coop_qp.visualization import LiveViewer

        viewer = LiveViewer(realtime_factor=1.0)
        observers.append(viewer)
    result = run(
        args.task,
        controller=args.controller,
        allocator=args.allocator,
        duration=args.duration,
        observers=observers,
        progress=not args.quiet,
    )
    print(format_summary(result.metrics))
    if args.json:
        write_json(Path(args.json), result.metrics.to_dict())
        print(f"metrics written to {args.json}")
    if args.save:
        path = result.log.save(args.save)
        print(f"run log written to {path}")
    if args.plot:
        from coop_qp.plotting import plot_run

        for path in plot_run(result.log, Path(args.plot)):
            print(f"plot written to {path}")
    if args.html:
        from coop_qp.visualization import write_html

        path = write_html(result.log, Path(args.html))
        print(f"replay written to {path} ({Path(path).stat().st_size / 1e6:.1f} MB)")
    if viewer is not None and sys.stdin.isatty():
        # The page dies with the process: replay the run until the user is done looking.
        viewer.play(result.log)
        input("The run is on the Meshcat page; press Enter to quit. ")
    return 0 if result.metrics.status == "ok" else 1


def _cmd_compare(args: argparse.Namespace) -> int:
    from coop_qp.api import run
    from coop_qp.controllers.registry import controller_entry

    controllers = args.controllers.split(",") if args.controllers else [None]
    allocators = args.allocators.split(",")
    rows = []
    for controller in controllers:
        name = controller
        entry = controller_entry(controller) if controller else None
        for allocator in allocators if (entry is None or entry.uses_allocator) else [None]:
            result = run(args.task, controller=name, allocator=allocator, progress=not args.quiet)
            rows.append(result.metrics)
    header = (
        f"{'controller':<18} {'allocator':<14} {'status':<8} {'pos max mm':>10} "
        f"{'rot max rad':>11} {'f_int N':>8} {'peak tau':>9} {'sat':>5} {'tick us':>8}"
    )
    print(header)
    print("-" * len(header))
    for m in rows:
        print(
            f"{m.controller:<18} {m.allocator or '-':<14} {m.status[:8]:<8} "
            f"{m.position_error_max_m * 1e3:10.3f} {m.orientation_error_max_rad:11.5f} "
            f"{m.internal_force_rms_N:8.2f} {m.peak_torque_ratio:9.3f} {m.saturated_ticks:5d} "
            f"{m.tick_time_median_us:8.0f}"
        )
    if args.json:
        write_json(Path(args.json), [m.to_dict() for m in rows])
        print(f"metrics written to {args.json}")
    return 0 if all(m.status == "ok" for m in rows) else 1


def _parse_values(text: str) -> list[float]:
    """``a:b:n`` (n values from a to b) or ``v1,v2,...``."""
    if ":" in text:
        a, b, n = text.split(":")
        return [float(x) for x in np.linspace(float(a), float(b), int(n))]
    return [float(x) for x in text.split(",")]


def _cmd_sweep(args: argparse.Namespace) -> int:
    from coop_qp.sweep import read_sweep, run_sweep

    out = Path(args.out)
    controllers = args.controllers.split(",") if args.controllers else [None]
    allocators = args.allocators.split(",") if args.allocators else [None]
    try:
        new, skipped = run_sweep(
            args.task,
            args.field,
            _parse_values(args.values),
            out,
            controllers,
            allocators,
            progress=not args.quiet,
        )
    except KeyboardInterrupt:
        print(
            f"coop-qp: interrupted; finished runs are in {out}: run the same command to resume.",
            file=sys.stderr,
        )
        return 130
    print(f"{new} runs done, {skipped} already in {out}")
    print(
        f"{args.field:>14} {'controller':<18} {'allocator':<14} {'status':<8} {'pos max mm':>10} "
        f"{'peak tau':>9} {'sat':>5}"
    )
    for row in read_sweep(out):
        print(
            f"{row['sweep_value']:14.4g} {row['controller']:<18} {row['allocator'] or '-':<14} "
            f"{row['status'][:8]:<8} {row['position_error_max_m'] * 1e3:10.3f} "
            f"{row['peak_torque_ratio']:9.3f} {row['saturated_ticks']:5d}"
        )
    return 0


def _cmd_replay(args: argparse.Namespace) -> int:
    from coop_qp.simulation.log import RunLog
    from coop_qp.visualization import write_html

    log = RunLog.load(args.run)
    path = write_html(log, Path(args.html))
    print(f"replay written to {path} ({Path(path).stat().st_size / 1e6:.1f} MB)")
    return 0


def _cmd_robots(args: argparse.Namespace) -> int:
    if args.check:
        from coop_qp.exceptions import ModelMismatchError
        from coop_qp.simulation.model_check import check_robot

        check = check_robot(args.check, states=args.states, seed=args.seed)
        print(check.report())
        if not check.ok:
            worst = ", ".join(
                f"{c.quantity} (max |diff| {c.max_error:.3g} at state {c.worst_state}"
                + (f", joint {c.worst_joint!r})" if c.worst_joint else ")")
                for c in check.mismatches
            )
            raise ModelMismatchError(
                f"Pinocchio and MuJoCo disagree on robot {check.robot.definition.name!r} "
                f"({check.urdf}): {worst}. Look for what one library reads differently from the "
                f"other in that joint's links: inertial origins, masses, joint axes, mimic tags."
            )
        return 0
    from coop_qp.arms.catalog import known_robots
    from coop_qp.arms.robot import Robot

    print(f"{'name':<10} {'joints':>6}  {'redundant':<9}  {'end effector':<16} description")
    for name in known_robots():
        r = Robot(name)
        print(
            f"{name:<10} {r.nv:>6}  {'yes' if r.is_redundant else 'no':<9}  "
            f"{r.definition.end_effector:<16} {r.definition.description}"
        )
    return 0


def _cmd_tasks(args: argparse.Namespace) -> int:
    from coop_qp.scenario.task_file import find_task, known_tasks, load_scenario

    for name in known_tasks():
        sc = load_scenario(find_task(name))
        arms = ", ".join(a.model for a in sc.arms)
        print(f"{name:<22} {sc.duration:5.1f} s  [{arms}]  {sc.controller.type}: {sc.description}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from coop_qp.scenario.task_file import DEFAULT_TASK

    parser = argparse.ArgumentParser(
        prog="coop-qp",
        description="Cooperative manipulation: several arms carrying one object, in MuJoCo.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("run", help="simulate one task with its controller in the loop")
    p.add_argument("task", nargs="?", default=DEFAULT_TASK, help="task name in tasks/ or a path")
    p.add_argument("--controller", help="override the task's controller type")
    p.add_argument("--allocator", help="override the task's allocator (alpha, equal, ...)")
    p.add_argument("--duration", type=float, help="override the task's duration [s]")
    p.add_argument("--json", help="write the metrics to this JSON file")
    p.add_argument("--save", help="write the full run log to this .npz file (for replay)")
    p.add_argument("--plot", help="write PNG plots of the run into this folder")
    p.add_argument("--html", help="write a self-contained HTML replay of the run")
    p.add_argument("--view", action="store_true", help="stream the run to a Meshcat page")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("compare", help="run one task with several allocators or controllers")
    p.add_argument("task", nargs="?", default=DEFAULT_TASK)
    p.add_argument("--allocators", default="alpha,equal,non_squeezing")
    p.add_argument("--controllers", help="comma-separated controller types (default: the task's)")
    p.add_argument("--json", help="write all metrics to this JSON file")
    p.add_argument("-q", "--quiet", action="store_true")
    p.set_defaults(func=_cmd_compare)

    p = sub.add_parser(
        "sweep", help="vary one task field; results go to a JSON-lines file as they finish"
    )
    p.add_argument("task", help="task name in tasks/ or a path")
    p.add_argument("field", help="dotted field, e.g. object.mass or robots.0.base.xyz.0")
    p.add_argument("values", help="a:b:n (n values from a to b) or v1,v2,...")
    p.add_argument("--out", required=True, help="JSON-lines output; rerun to resume")
    p.add_argument("--allocators", help="comma-separated allocators (default: the task's)")
    p.add_argument("--controllers", help="comma-separated controllers (default: the task's)")
    p.add_argument("-q", "--quiet", action="store_true")
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("replay", help="write the HTML replay of a saved run")
    p.add_argument("run", help="a run log saved with 'coop-qp run --save'")
    p.add_argument("--html", required=True, help="output HTML file")
    p.set_defaults(func=_cmd_replay)

    p = sub.add_parser("robots", help="list the robot models, or check one robot file")
    p.add_argument(
        "--check",
        metavar="FILE",
        help="load a robot file (or name) in Pinocchio and MuJoCo and compare their dynamics",
    )
    p.add_argument("--states", type=int, default=20, help="random states to compare at")
    p.add_argument("--seed", type=int, default=0, help="seed of the random states")
    p.set_defaults(func=_cmd_robots)
    sub.add_parser("tasks", help="list the shipped tasks").set_defaults(func=_cmd_tasks)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except CoopQPError as exc:
        print(f"coop-qp: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("coop-qp: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
