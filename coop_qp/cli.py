"""The ``coop-qp`` command line.

coop-qp run [TASK] [--controller NAME] [--allocator NAME] [--json PATH] [--save RUN.npz]
            [--plot DIR] [--html OUT.html] [--view] [--duration S]
coop-qp compare [TASK] [--allocators a,b] [--controllers c,d] [--duration S] [--json PATH]
                [--plot DIR]
coop-qp sweep TASK FIELD VALUES --out STORE.jsonl [--workers N] [--cluster ADDRESS]
coop-qp stress TASK --vary FIELD=LO:HI [--direction up|down] [--tol T | --grid N]
               [--allocators a,b] [--controllers c,d] [--workers N] [--cluster ADDRESS]
               [--json PATH] [--plot DIR] [--out STORE.jsonl]
coop-qp replay RUN.npz --html OUT.html
coop-qp robots | tasks
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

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


def _limits(args: argparse.Namespace) -> Any:
    """The status thresholds given on the command line (None: the task's ``[limits]``)."""
    from coop_qp.status import StatusLimits

    given = {
        "position_error_max": args.max_position_error,
        "orientation_error_max": args.max_orientation_error,
        "torque_ratio_max": args.max_torque_ratio,
    }
    if all(v is None for v in given.values()):
        return None
    from coop_qp.scenario.task_file import load_scenario

    return load_scenario(args.task).limits.replace(**given) if args.task else StatusLimits()


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def _add_limit_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--max-position-error",
        type=_positive,
        metavar="M",
        help="object position error [m] beyond which a run's status is tracking_lost "
        "(default: the task's [limits], else 0.01)",
    )
    p.add_argument(
        "--max-orientation-error",
        type=_positive,
        metavar="RAD",
        help="orientation error [rad] for tracking_lost (default 0.05)",
    )
    p.add_argument(
        "--max-torque-ratio",
        type=_positive,
        metavar="R",
        help="|tau|/limit beyond which a tick is saturated (default 1.0)",
    )


def _check_outputs(args: argparse.Namespace) -> None:
    """Every output path is checked before the first run."""
    from coop_qp.outputs import check_output_path

    if getattr(args, "json", None) and args.json != "-":
        check_output_path(args.json, "--json")
    if getattr(args, "plot", None):
        check_output_path(args.plot, "--plot", folder=True)
    if getattr(args, "out", None):
        check_output_path(args.out, "--out")


def _write_json(path: str, data: Any, out: Any) -> None:
    from coop_qp.outputs import atomic_write_text

    text = json.dumps(data, indent=2, default=json_default) + "\n"
    if path == "-":
        sys.stdout.write(text)
        return
    atomic_write_text(path, text)
    print(f"metrics written to {path}", file=out)


def _cmd_compare(args: argparse.Namespace) -> int:
    from coop_qp.comparison import compare
    from coop_qp.sweep import split_names

    _check_outputs(args)
    limits = _limits(args)
    # Progress and tables go to stderr when the JSON goes to stdout.
    out = sys.stderr if args.json == "-" else sys.stdout

    def line(k: int, n: int, strategy: Any, row: dict[str, Any]) -> None:
        if not args.quiet:
            detail = f" ({row['status_detail']})" if row.get("status_detail") else ""
            print(f"[{k}/{n}] {strategy.name}: {row['status']}{detail}", file=out, flush=True)

    result = compare(
        args.task,
        controllers=split_names(args.controllers),
        allocators=split_names(args.allocators),
        duration=args.duration,
        limits=limits,
        progress=not args.quiet,
        on_run=line,
    )
    print(result.table(), file=out)
    if args.json:
        _write_json(args.json, result.to_dicts(), out)
    if args.plot:
        from coop_qp.plotting import plot_compare

        for path in plot_compare(result, Path(args.plot)):
            print(f"plot written to {path}", file=out)
    return 0 if result.all_ok else 1


def _interrupted(store: str) -> int:
    print(
        f"coop-qp: interrupted; finished runs are in {store}: run the same command to resume.",
        file=sys.stderr,
    )
    return 130


def _cmd_sweep(args: argparse.Namespace) -> int:
    from coop_qp.sweep import parse_values, run_sweep, split_names

    values = parse_values(args.values)
    _check_outputs(args)
    try:
        result = run_sweep(
            args.task,
            args.field,
            values,
            args.out,
            controllers=split_names(args.controllers),
            allocators=split_names(args.allocators),
            duration=args.duration,
            limits=_limits(args),
            workers=args.workers,
            cluster=args.cluster,
            progress=not args.quiet,
        )
    except KeyboardInterrupt:
        return _interrupted(args.out)
    print(f"{result.new} runs done, {result.cached} already in {args.out}")
    print(
        f"{args.field:>14} {'strategy':<18} {'status':<17} {'pos max mm':>10} "
        f"{'peak tau':>9} {'sat':>5}"
    )
    for row in result.records:
        if row["status"] == "invalid":
            print(
                f"{row['sweep_value']:14.4g} {row['strategy']:<18} invalid: {row['status_detail']}"
            )
            continue
        print(
            f"{row['sweep_value']:14.4g} {row['strategy']:<18} {row['status']:<17} "
            f"{row['position_error_max_m'] * 1e3:10.3f} {row['peak_torque_ratio']:9.3f} "
            f"{row['saturated_ticks']:5d}"
        )
    return 0


def _cmd_stress(args: argparse.Namespace) -> int:
    from coop_qp.limit_search import stress
    from coop_qp.sweep import parse_vary, split_names

    field, lo, hi = parse_vary(args.vary)
    args.out = args.out or str(Path("stress") / f"{Path(args.task).stem}.jsonl")
    _check_outputs(args)
    store = args.out
    try:
        result = stress(
            args.task,
            field,
            lo,
            hi,
            store,
            controllers=split_names(args.controllers),
            allocators=split_names(args.allocators),
            direction=args.direction,
            tolerance=args.tol,
            grid=args.grid,
            duration=args.duration,
            limits=_limits(args),
            workers=args.workers,
            cluster=args.cluster,
            progress=not args.quiet,
        )
    except KeyboardInterrupt:
        return _interrupted(store)
    out = sys.stderr if args.json == "-" else sys.stdout
    print(f"{result.new} runs done, {result.cached} already in {store}", file=out)
    print(result.table(), file=out)
    if args.json:
        _write_json(args.json, result.to_dict(), out)
    if args.plot:
        from coop_qp.plotting import plot_stress

        for path in plot_stress(result, Path(args.plot)):
            print(f"plot written to {path}", file=out)
    return 0


def _workers(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"needs at least 1 worker, got {n}")
    return n


def _cmd_replay(args: argparse.Namespace) -> int:
    from coop_qp.simulation.log import RunLog
    from coop_qp.visualization import write_html

    log = RunLog.load(args.run)
    path = write_html(log, Path(args.html))
    print(f"replay written to {path} ({Path(path).stat().st_size / 1e6:.1f} MB)")
    return 0


def _cmd_robots(args: argparse.Namespace) -> int:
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

    p = sub.add_parser("compare", help="run one task with every allocation strategy, side by side")
    p.add_argument("task", nargs="?", default=DEFAULT_TASK)
    p.add_argument(
        "--allocators", help="comma-separated allocators (default: every registered one)"
    )
    p.add_argument("--controllers", help="comma-separated controller types (default: the task's)")
    p.add_argument("--duration", type=float, help="override the task's duration [s]")
    p.add_argument("--json", help="write the metrics of every run to this JSON file ('-': stdout)")
    p.add_argument("--plot", help="write comparison figures (PNG) into this folder")
    _add_limit_options(p)
    p.add_argument("-q", "--quiet", action="store_true")
    p.set_defaults(func=_cmd_compare)

    for name, helptext in (
        ("sweep", "vary one task field over given values; every run goes to a JSON-lines store"),
        ("stress", "find each strategy's limit along one task field (bisection or grid)"),
    ):
        p = sub.add_parser(name, help=helptext)
        p.add_argument("task", help="task name in tasks/ or a path")
        if name == "sweep":
            p.add_argument("field", help="dotted field, e.g. object.mass or robots.0.base.xyz.0")
            p.add_argument("values", help="a:b:n (n values from a to b) or v1,v2,...")
            p.add_argument("--out", required=True, help="JSON-lines store; rerun to resume")
            p.add_argument("--allocators", help="comma-separated allocators (default: the task's)")
            p.add_argument("--workers", type=_workers, default=1, help="worker processes")
        else:
            p.add_argument(
                "--vary",
                required=True,
                metavar="FIELD=LO:HI",
                help="dotted numeric field and range, e.g. object.mass=1:12",
            )
            p.add_argument(
                "--allocators", help="comma-separated allocators (default: every registered one)"
            )
            p.add_argument(
                "--direction",
                choices=["up", "down"],
                default="up",
                help="up: largest ok value (default); down: smallest ok value",
            )
            p.add_argument(
                "--tol",
                type=float,
                help="tolerance on the limit [unit of the field] (1%% of the range)",
            )
            p.add_argument("--grid", type=int, metavar="N", help="N evenly spaced values instead")
            p.add_argument(
                "--out", help="JSON-lines store; rerun to resume (default stress/TASK.jsonl)"
            )
            p.add_argument("--json", help="write limits and runs to this JSON file ('-': stdout)")
            p.add_argument("--plot", help="write the stress figures (PNG) into this folder")
            p.add_argument(
                "--workers",
                type=_workers,
                default=None,
                help="worker processes (default: all cores)",
            )
        p.add_argument("--controllers", help="comma-separated controllers (default: the task's)")
        p.add_argument("--duration", type=float, help="override the task's duration [s]")
        p.add_argument(
            "--cluster",
            metavar="ADDRESS",
            help='a Dask scheduler (tcp://host:8786) to run on; pip install "coop_qp[cluster]"',
        )
        _add_limit_options(p)
        p.add_argument("-q", "--quiet", action="store_true")
        p.set_defaults(func=_cmd_sweep if name == "sweep" else _cmd_stress)

    p = sub.add_parser("replay", help="write the HTML replay of a saved run")
    p.add_argument("run", help="a run log saved with 'coop-qp run --save'")
    p.add_argument("--html", required=True, help="output HTML file")
    p.set_defaults(func=_cmd_replay)

    sub.add_parser("robots", help="list the robot models").set_defaults(func=_cmd_robots)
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
