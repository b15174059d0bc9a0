"""The ``coop-qp`` command line.

coop-qp run [TASK] [--controller NAME] [--allocator NAME] [--json PATH|-] [--save RUN.npz]
            [--plot DIR] [--html OUT.html] [--view] [--duration S] [--seed N]
            [--set FIELD=VALUE ...]
coop-qp compare [TASK] [--allocators a,b] [--controllers c,d] [--duration S] [--json PATH]
                [--plot DIR]
coop-qp sweep TASK FIELD VALUES --out STORE.jsonl [--workers N] [--cluster ADDRESS]
coop-qp stress TASK --vary FIELD=LO:HI [--direction up|down] [--tol T | --grid N]
               [--allocators a,b] [--controllers c,d] [--workers N] [--cluster ADDRESS]
               [--json PATH] [--plot DIR] [--out STORE.jsonl] [--trials N --success P]
coop-qp campaign TASK --trials N [--seed S] [--allocators a,b] [--controllers c,d]
                 [--workers N | --cluster ADDRESS] [--out RUNS.jsonl] [--json PATH|-]
                 [--plot DIR] [--html REPORT.html]
coop-qp replay RUN.npz --html OUT.html
coop-qp robots [--check FILE] | tasks
coop-qp --version

Exit codes: 0 the run ended ok; 1 the run failed (its status says how); 2 bad input (a task
or robot file, an option, an output path, a run log), with a message naming it; 3 an
internal error, with a request to report it and the path of the saved traceback;
130 interrupted (Ctrl-C or SIGTERM); 141 the reader of stdout went away (``| head``).
"""

from __future__ import annotations

import argparse
import datetime
import os
import sys
import tempfile
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from coop_qp.exceptions import CoopQPError
from coop_qp.metrics import to_json
from coop_qp.outputs import atomic_write_text, check_distinct, check_output_path
from coop_qp.status import status_help
from coop_qp.terminal import resume_hint, say, sigterm_as_interrupt, silence
from coop_qp.text import safe_text

EXIT_OK = 0  # the run ended with status ok
EXIT_RUN_FAILED = 1  # the run ended, with a status that says what went wrong
EXIT_BAD_INPUT = 2  # a task/robot file, an option, an output path or a run log is wrong
EXIT_INTERNAL = 3  # a bug in coop_qp: a traceback is saved for the report
EXIT_INTERRUPTED = 130  # Ctrl-C
EXIT_BROKEN_PIPE = 141  # stdout closed by its reader (128 + SIGPIPE, as a shell reports)

EXIT_CODES_HELP = f"""exit codes:
  {EXIT_OK}    the run ended with status ok
  {EXIT_RUN_FAILED}    the run ended with another status (saturated, diverged, ...)
  {EXIT_BAD_INPUT}    bad input: a task or robot file, an option, an output path, a run log
  {EXIT_INTERNAL}    internal error: please report it with the traceback file it names
  {EXIT_INTERRUPTED}  interrupted (Ctrl-C or SIGTERM)
  {EXIT_BROKEN_PIPE}  the reader of the output went away (e.g. '| head')"""


def write_json(path: Path, data: Any) -> None:
    """Write metrics as strict JSON (non-finite numbers as ``null``), atomically."""
    atomic_write_text(path, to_json(data))


def _task_input(task: str | None) -> dict[str, Path]:
    """The task file a command reads, as an input that no output may overwrite; a file in
    the current folder that shadows a shipped task is named on stderr."""
    from coop_qp.scenario.task_file import find_task, shipped_task

    if not task:
        return {}
    path = find_task(task)
    shipped = shipped_task(task)
    if shipped is not None and shipped.resolve() != path.resolve():
        say(f"coop-qp: task {task}: using the file {path}, not the shipped task", sys.stderr)
    return {"TASK": path}


def _write_stdout(text: str) -> None:
    """Write ``text`` as it is to stdout (``--json -``); a reader that went away (``| head``)
    is not an error."""
    try:
        sys.stdout.write(text)
        sys.stdout.flush()
    except BrokenPipeError:
        silence(sys.stdout)


def _run_outputs(args: argparse.Namespace, task: Path | None) -> dict[str, Path]:
    """Check (and create the folders of) every output path of ``run`` before simulating."""
    from coop_qp.simulation.log import RunLog

    out: dict[str, Path] = {}
    if args.plot:
        _require("matplotlib", "--plot", "plots")
    if args.html or args.view:
        _require("meshcat", "--html" if args.html else "--view", "viewer")
    json_file = None if args.json == "-" else args.json
    for key, given in (("json", json_file), ("save", args.save), ("html", args.html)):
        if given is None:
            continue
        path = RunLog.save_path(given) if key == "save" and given.strip() else given
        out[key] = check_output_path(path, f"--{key}")
        if key == "save":
            from coop_qp.simulation.log_formats import check_save_format

            check_save_format(out["save"])
    if args.plot is not None:
        out["plot"] = check_output_path(args.plot, "--plot", folder=True)
    check_distinct(
        {f"--{k}": v for k, v in out.items() if k != "plot"}, {"TASK": task} if task else {}
    )
    return out


def _cmd_run(args: argparse.Namespace) -> int:
    from coop_qp.api import check_overrides, run
    from coop_qp.metrics import format_summary, path_notice
    from coop_qp.scenario.task_file import load_scenario
    from coop_qp.simulation.observer import RunObserver

    task = _task_input(args.task).get("TASK")
    scenario = load_scenario(task if task is not None else args.task, _overrides(args))
    check_overrides(
        scenario,
        args.controller,
        args.allocator,
        args.duration,
        labels=("--controller", "--allocator", "--duration"),
    )
    outputs = _run_outputs(args, task)
    observers: list[RunObserver] = []
    viewer = None
    if args.view:
        from coop_qp.visualization import LiveViewer

        viewer = LiveViewer(realtime_factor=1.0)
        observers.append(viewer)
    result = run(
        scenario,
        controller=args.controller,
        allocator=args.allocator,
        duration=args.duration,
        observers=observers,
        progress=not args.quiet,
        seed=args.seed,
    )
    # With '--json -' the JSON alone goes to stdout, what is for a reader to stderr.
    echo: Callable[[str], None] = say if args.json != "-" else (lambda text: say(text, sys.stderr))
    echo(format_summary(result.metrics))
    notice = path_notice(result.metrics)
    if notice is not None:
        say(f"coop-qp: {notice}", sys.stderr)
    if args.json == "-":
        _write_stdout(to_json(result.to_dict()))
    echo(_sources(scenario))
    if "json" in outputs:
        write_json(outputs["json"], result.to_dict())
        echo(f"metrics written to {outputs['json']}")
    judged = result.judged_log()  # what the saved log, the figure and the replay show
    if "save" in outputs:
        path = judged.save(outputs["save"])
        echo(f"run log written to {path}")
    if result.log.ticks == 0 and ("plot" in outputs or "html" in outputs):
        say(
            "coop-qp: the run stopped before its first tick: no plot or replay to write.",
            sys.stderr,
        )
    else:
        if "plot" in outputs:
            from coop_qp.plotting import run_figures, write_figures

            for path in write_figures(run_figures(judged), outputs["plot"]):
                echo(f"plot written to {path}")
        if "html" in outputs:
            from coop_qp.visualization import write_html

            path = write_html(judged, outputs["html"])
            echo(f"replay written to {path} ({Path(path).stat().st_size / 1e6:.1f} MB)")
    if viewer is not None and sys.stdin.isatty():
        # The page dies with the process: replay the run until the user is done looking.
        viewer.play(result.log)
        input("The run is on the Meshcat page; press Enter to quit. ")
    return EXIT_OK if result.metrics.status == "ok" else EXIT_RUN_FAILED


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    """The ``--set FIELD=VALUE`` options, parsed (values as TOML), in order."""
    from coop_qp.scenario.overrides import parse_assignments

    return parse_assignments(getattr(args, "set", None))


def _require(module: str, option: str, extra: str) -> None:
    """Refuse an option whose optional dependency is missing, naming the extra to install.

    Raises:
        OptionalDependencyError: ``module`` cannot be imported.
    """
    import importlib.util

    from coop_qp.exceptions import OptionalDependencyError

    if importlib.util.find_spec(module) is None:
        raise OptionalDependencyError(
            f'{option} needs {module}, which is not installed: pip install "coop_qp[{extra}]"'
        )


def _sources(scenario: Any) -> str:
    """The line that names the task file and the robot files a run read."""
    from coop_qp.arms.catalog import robot_definition

    robots: dict[str, Any] = {}
    for arm in scenario.arms:
        robots.setdefault(arm.model, robot_definition(arm.model).source)
    used = ", ".join(f"{name} from {path}" for name, path in robots.items())
    return f"  task file {scenario.path}; robots {used}"


def _add_set_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--set",
        action="append",
        metavar="FIELD=VALUE",
        help="set a task field over the file's (repeatable): a dotted path as in stress "
        "--vary (robots.0.base.xyz.2, robots.*.grasp.friction) and a TOML value, e.g. "
        "--set object.mass=3.5 --set controller.type=qp",
    )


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

    if not args.task:
        return StatusLimits()
    return load_scenario(args.task, _overrides(args)).limits.replace(**given)


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be zero or positive, got {value}")
    return value


def _add_seed_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--seed",
        type=_seed,
        metavar="N",
        help="seed of every random draw of the task's [perturbations] (default: its seed, "
        "else 0); every strategy sees the same draws",
    )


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
    """Every output path is checked before the first run; none may be the task file, the
    store or another output."""
    json_path = getattr(args, "json", None)
    if json_path is not None and json_path != "-":
        check_output_path(json_path, "--json")
    if getattr(args, "plot", None) is not None:
        _require("matplotlib", "--plot", "plots")
        check_output_path(args.plot, "--plot", folder=True)
    if getattr(args, "out", None) is not None:
        check_output_path(args.out, "--out")
    html_path = getattr(args, "html", None)
    if html_path is not None:
        check_output_path(html_path, "--html")
    check_distinct(
        {
            "--out": getattr(args, "out", None),
            "--json": None if json_path == "-" else json_path,
            "--html": html_path,
        },
        _task_input(args.task),
    )


def _write_json(path: str, data: Any, out: Any) -> None:
    """Strict JSON (``null`` for non-finite numbers) to ``path``, atomically, or to stdout."""
    text = to_json(data)
    if path == "-":
        sys.stdout.write(text)
        return
    atomic_write_text(path, text)
    say(f"metrics written to {path}", out)


def _cmd_compare(args: argparse.Namespace) -> int:
    from coop_qp.studies.compare import compare
    from coop_qp.studies.sweep import split_names

    _check_outputs(args)
    limits = _limits(args)
    # Progress and tables go to stderr when the JSON goes to stdout.
    out = sys.stderr if args.json == "-" else sys.stdout

    def line(k: int, n: int, strategy: Any, row: dict[str, Any]) -> None:
        if not args.quiet:
            detail = f" ({row['status_detail']})" if row.get("status_detail") else ""
            say(f"[{k}/{n}] {strategy.name}: {row['status']}{detail}", out)

    result = compare(
        args.task,
        controllers=split_names(args.controllers),
        allocators=split_names(args.allocators),
        duration=args.duration,
        limits=limits,
        progress=not args.quiet,
        on_run=line,
        seed=args.seed,
        overrides=_overrides(args),
    )
    say(result.table(), out)
    if args.json:
        _write_json(args.json, result.to_dicts(), out)
    if args.plot:
        from coop_qp.plotting import compare_figures, write_figures

        for path in write_figures(compare_figures(result), Path(args.plot)):
            say(f"plot written to {path}", out)
    return 0 if result.all_ok else 1


def _interrupted(store: str) -> int:
    say(resume_hint(store), sys.stderr)
    return EXIT_INTERRUPTED


def _all_invalid(records: Sequence[dict[str, Any]]) -> int | None:
    """Exit 2 with the first reason when no point of a sweep or stress could be built."""
    if records and all(r.get("status") == "invalid" for r in records):
        say(
            f"coop-qp: error: every one of the {len(records)} runs is invalid (no run could be "
            f"built); the first: {records[0].get('status_detail')}",
            sys.stderr,
        )
        return EXIT_BAD_INPUT
    return None


def _cmd_sweep(args: argparse.Namespace) -> int:
    from coop_qp.metrics import path_footnote, record_compiled
    from coop_qp.studies.sweep import parse_values, run_sweep, split_names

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
            seed=args.seed,
            overrides=_overrides(args),
        )
    except KeyboardInterrupt:
        return _interrupted(args.out)
    say(f"{result.new} runs done, {result.cached} already in {args.out}")
    say(
        f"{args.field:>14} {'strategy':<18} {'status':<17} {'pos max mm':>10} "
        f"{'peak tau':>9} {'sat':>5}"
    )
    for row in result.records:
        if row["status"] == "invalid":
            say(
                f"{row['sweep_value']:14.4g} {safe_text(row['strategy']):<18} invalid: "
                f"{safe_text(row['status_detail'])}"
            )
            continue
        say(
            f"{row['sweep_value']:14.4g} {safe_text(row['strategy']):<18} "
            f"{safe_text(row['status']):<17} "
            f"{_num(row.get('position_error_max_m'), 1e3):>10} "
            f"{_num(row.get('peak_torque_ratio')):>9} {row.get('saturated_ticks')!s:>5}"
            + ("*" if record_compiled(row) is False else "")
        )
    note = path_footnote(result.records)
    if note is not None:
        say(note)
    failed = _all_invalid(result.records)
    return EXIT_OK if failed is None else failed


def _num(value: Any, scale: float = 1.0) -> str:
    """A metric of a store record for a table (``-`` where it has none)."""
    return f"{value * scale:.3f}" if isinstance(value, int | float) else "-"


def _cmd_stress(args: argparse.Namespace) -> int:
    from coop_qp.studies.stress import stress
    from coop_qp.studies.sweep import parse_vary, split_names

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
            seed=args.seed,
            trials=args.trials,
            success=args.success,
            overrides=_overrides(args),
        )
    except KeyboardInterrupt:
        return _interrupted(store)
    out = sys.stderr if args.json == "-" else sys.stdout
    say(f"{result.new} runs done, {result.cached} already in {store}", out)
    say(result.table(), out)
    if args.json:
        _write_json(args.json, result.to_dict(), out)
    if args.plot:
        from coop_qp.plotting import stress_figures, write_figures

        for path in write_figures(stress_figures(result), Path(args.plot)):
            say(f"plot written to {path}", out)
    failed = _all_invalid(result.runs)
    return EXIT_OK if failed is None else failed


def _cmd_campaign(args: argparse.Namespace) -> int:
    from coop_qp.studies.campaign import campaign, check_trials
    from coop_qp.studies.sweep import split_names

    check_trials(args.trials, what="--trials")
    args.out = args.out or str(Path("campaigns") / f"{Path(args.task).stem}.jsonl")
    _check_outputs(args)
    store = args.out
    out = sys.stderr if args.json == "-" else sys.stdout
    try:
        result = campaign(
            args.task,
            args.trials,
            store,
            seed=args.seed,
            controllers=split_names(args.controllers),
            allocators=split_names(args.allocators),
            duration=args.duration,
            limits=_limits(args),
            workers=args.workers,
            cluster=args.cluster,
            progress=not args.quiet,
            overrides=_overrides(args),
        )
    except KeyboardInterrupt:
        return _interrupted(store)
    say(f"{result.new} runs done, {result.cached} already in {store}", out)
    if result.timing is not None and result.timing.runs:
        say(result.timing.summary(), out)
    say(result.table(), out)
    if args.json:
        _write_json(args.json, result.to_dict(), out)
    if args.plot:
        from coop_qp.plotting import campaign_figures, write_figures

        for path in write_figures(campaign_figures(result), Path(args.plot)):
            say(f"plot written to {path}", out)
    if args.html:
        from coop_qp.studies.campaign_report import write_campaign_report

        path = write_campaign_report(result, args.html)
        say(f"report written to {path} ({Path(path).stat().st_size / 1e6:.1f} MB)", out)
    runs = [r for rows in result.records.values() for r in rows]
    failed = _all_invalid(runs)
    return EXIT_OK if failed is None else failed


def _fraction(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0.0 < value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be above 0 and at most 1, got {text}")
    return value


def _trials(text: str) -> int:
    from coop_qp.bounds import MAX_TRIALS, check_count

    try:
        return check_count("--trials", float(text), 1, MAX_TRIALS)
    except (ValueError, CoopQPError) as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--trials: ")) from None


def _workers(text: str) -> int:
    from coop_qp.studies.workers import check_workers

    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    try:
        return check_workers(n)
    except CoopQPError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--workers: ")) from None


def _states(text: str) -> int:
    from coop_qp.bounds import MAX_STATES, check_count

    try:
        return check_count("--states", float(text), 1, MAX_STATES)
    except (ValueError, CoopQPError) as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--states: ")) from None


def _cmd_replay(args: argparse.Namespace) -> int:
    from coop_qp.simulation.log import RunLog
    from coop_qp.visualization import write_html

    html = check_output_path(args.html, "--html")
    check_distinct({"--html": html}, {"RUN": args.run})
    log = RunLog.load(args.run)
    path = write_html(log, html)
    say(f"replay written to {path} ({Path(path).stat().st_size / 1e6:.1f} MB)")
    return EXIT_OK


def _cmd_robots(args: argparse.Namespace) -> int:
    if args.check:
        from coop_qp.exceptions import ModelMismatchError
        from coop_qp.simulation.model_check import check_robot

        check = check_robot(args.check, states=args.states, seed=args.seed)
        say(check.report())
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

    say(f"{'name':<10} {'joints':>6}  {'redundant':<9}  {'end effector':<16} description")
    broken = []
    for name in known_robots():
        try:
            r = Robot(name)
        except CoopQPError as exc:
            broken.append(f"{name}: {exc}")
            continue
        say(
            f"{safe_text(name):<10} {r.nv:>6}  {'yes' if r.is_redundant else 'no':<9}  "
            f"{safe_text(r.definition.end_effector):<16} {safe_text(r.definition.description)}"
        )
    for line in broken:
        say(f"coop-qp: broken robot file {line}", sys.stderr)
    return EXIT_BAD_INPUT if broken else EXIT_OK


def _cmd_compile(args: argparse.Namespace) -> int:
    import time

    from coop_qp.display import shorten
    from coop_qp.warmup import WarmUpReport, compile_kernels, summary

    def line(k: int, n: int, report: WarmUpReport) -> None:
        if args.quiet:
            return
        what = ", ".join(name.rsplit(".", 1)[-1] for name, _ in report.compiled)
        done = f"compiled {what}" if what else "nothing new"
        if report.problem is not None:
            done = f"not admitted ({shorten(report.problem, 70)})"
        say(f"[{k}/{n}] {safe_text(report.job.label())}: {done} ({report.seconds:.1f} s)")

    start = time.perf_counter()
    reports = compile_kernels(workers=args.workers, on_job=line)
    lines = list(summary(reports, time.perf_counter() - start))
    for text in lines if not args.quiet else lines[-1:]:
        say(text)
    return EXIT_OK


def _cmd_tasks(args: argparse.Namespace) -> int:
    from coop_qp.scenario.task_file import find_task, known_tasks, load_scenario

    broken = []
    for name in known_tasks():
        try:
            sc = load_scenario(find_task(name))
        except CoopQPError as exc:
            broken.append(str(exc))
            continue
        arms = ", ".join(safe_text(a.model) for a in sc.arms)
        say(
            f"{safe_text(name):<22} {sc.duration:5.1f} s  [{arms}]  {sc.controller.type}: "
            f"{safe_text(sc.description)}"
        )
    for line in broken:
        say(f"coop-qp: broken task file {line}", sys.stderr)
    return EXIT_BAD_INPUT if broken else EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    from coop_qp.scenario.task_file import DEFAULT_TASK
    from coop_qp.version import __version__

    parser = argparse.ArgumentParser(
        prog="coop-qp",
        description="Cooperative manipulation: several arms carrying one object, in MuJoCo.",
        epilog=f"{_choices_help_or_problem()}\n\n{status_help()}\n\n{EXIT_CODES_HELP}",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"coop-qp {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser(
        "run",
        help="simulate one task with its controller in the loop",
        epilog=f"{_choices_help_or_problem()}\n\n{status_help()}\n\n{EXIT_CODES_HELP}",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("task", nargs="?", default=DEFAULT_TASK, help="task name in tasks/ or a path")
    p.add_argument("--controller", help="override the task's controller type")
    p.add_argument("--allocator", help="override the task's allocator (alpha, equal, ...)")
    p.add_argument(
        "--duration",
        type=_float,
        help="override the task's duration [s] (positive, at least one step)",
    )
    p.add_argument("--json", help="write the metrics to this JSON file ('-': stdout)")
    p.add_argument(
        "--save",
        help="write the run log to this file: RUN.npz (the full log, for replay), RUN.parquet "
        "(one row per tick) or RUN.mcap (Foxglove); the last two need coop_qp[logs]",
    )
    p.add_argument("--plot", help="write PNG plots of the run into this folder")
    p.add_argument("--html", help="write a self-contained HTML replay of the run")
    p.add_argument("--view", action="store_true", help="stream the run to a Meshcat page")
    _add_seed_option(p)
    _add_set_option(p)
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
    _add_set_option(p)
    _add_limit_options(p)
    _add_seed_option(p)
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
            p.add_argument(
                "--trials",
                type=_trials,
                metavar="N",
                help="runs per value, on the seeds S + k of the task's [perturbations] (the "
                "same N worlds at every value); a value is ok when --success of them are",
            )
            p.add_argument(
                "--success",
                type=_fraction,
                metavar="P",
                help="with --trials: the fraction of trials that must be ok (default 1)",
            )
        p.add_argument("--controllers", help="comma-separated controllers (default: the task's)")
        p.add_argument("--duration", type=float, help="override the task's duration [s]")
        p.add_argument(
            "--cluster",
            metavar="ADDRESS",
            help='a Dask scheduler (tcp://host:8786) to run on; pip install "coop_qp[cluster]"',
        )
        _add_set_option(p)
        _add_limit_options(p)
        _add_seed_option(p)
        p.add_argument("-q", "--quiet", action="store_true")
        p.set_defaults(func=_cmd_sweep if name == "sweep" else _cmd_stress)

    p = sub.add_parser(
        "campaign",
        help="many paired trials of every strategy on a perturbed task, with statistics",
        description="Trial k of every strategy uses the seed S + k of the task's "
        "[perturbations] (S: --seed, else the task's seed): every strategy meets the same "
        "worlds. Per strategy: the success rate with its Wilson 95%% interval, the statuses, "
        "median / p90 / worst of the metrics; per pair: the trials each won alone (exact "
        "McNemar test) and the median paired difference of the peak torque ratio. Every run "
        "goes to a JSON-lines store: rerun the same command to resume.",
    )
    p.add_argument("task", help="task name in tasks/ or a path")
    p.add_argument("--trials", type=_trials, required=True, metavar="N", help="trials per strategy")
    p.add_argument(
        "--allocators", help="comma-separated allocators (default: every registered one)"
    )
    p.add_argument("--controllers", help="comma-separated controllers (default: the task's)")
    p.add_argument("--duration", type=float, help="override the task's duration [s]")
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--workers", type=_workers, default=None, help="worker processes (default: all cores)"
    )
    where.add_argument(
        "--cluster",
        metavar="ADDRESS",
        help='a Dask scheduler (tcp://host:8786) to run on; pip install "coop_qp[cluster]"',
    )
    p.add_argument("--out", help="JSON-lines store; rerun to resume (default campaigns/TASK.jsonl)")
    p.add_argument("--json", help="write the statistics to this JSON file ('-': stdout)")
    p.add_argument("--plot", help="write the campaign figures (PNG) into this folder")
    p.add_argument("--html", metavar="REPORT.html", help="write a self-contained report page")
    p.add_argument(
        "--seed",
        type=_seed,
        metavar="S",
        help="base seed: trial k uses S + k (default: the task's [perturbations] seed, else 0)",
    )
    _add_limit_options(p)
    _add_set_option(p)
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_campaign)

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
    p.add_argument(
        "--states", type=_states, default=20, help="random states to compare at (1 to 10000)"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the random states")
    p.set_defaults(func=_cmd_robots)
    sub.add_parser("tasks", help="list the shipped tasks").set_defaults(func=_cmd_tasks)
    p = sub.add_parser(
        "compile",
        help="compile every control kernel the tasks use, once, in parallel processes",
        description="Compile the numba kernels of every known task and registered strategy "
        "into their cache (coop_qp/kernels/__pycache__), in parallel processes, so that no "
        "later run or test pays for it. Prints what each kernel took.",
    )
    p.add_argument("--workers", type=_workers, help="processes (default: the CPU cores available)")
    p.add_argument("-q", "--quiet", action="store_true", help="only the final line")
    p.set_defaults(func=_cmd_compile)
    return parser


def _float(text: str) -> float:
    """argparse type for a number; the range is checked against the task (one message)."""
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None


def choices_help() -> str:
    """The controllers (with their parameters) and the allocators, from the registries."""
    from coop_qp.allocators.registry import allocator_registry
    from coop_qp.controllers.registry import controller_registry
    from coop_qp.params import describe

    lines = ["controllers (--controller, [controller] type):"]
    for name, entry in controller_registry().items():
        uses = " (uses an allocator)" if entry.uses_allocator else ""
        lines.append(f"  {name:<18} {entry.summary}{uses}")
        for pname, default, unit, text in describe(entry.params):
            unit_text = f" [{unit}]" if unit else ""
            lines.append(f"      {pname} = {default}{unit_text}  {text}".rstrip())
    lines.append("allocators (--allocator, [controller] allocator):")
    for name, alloc in allocator_registry().items():
        lines.append(f"  {name:<18} {alloc.summary}")
    return "\n".join(lines)


def _choices_help_or_problem() -> str:
    """:func:`choices_help`, or why it cannot be listed (a broken plugin must not break
    ``--help`` and ``--version``: the error comes when a command needs the registry)."""
    try:
        return choices_help()
    except CoopQPError as exc:
        return f"controllers and allocators: cannot be listed: {safe_text(exc)}"


def _internal_error(exc: BaseException) -> int:
    """Save the traceback to a file, print one line asking for a report; exit code 3."""
    text = "".join(traceback.format_exception(exc))
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    path = Path(tempfile.gettempdir()) / f"coop_qp-crash-{stamp}-{os.getpid()}.txt"
    try:
        atomic_write_text(path, f"coop-qp {' '.join(sys.argv[1:])}\n\n{text}")
        where = f"the traceback is in {path}"
    except OSError:
        where = "the traceback could not be saved"
        sys.stderr.write(text)
    say(
        f"coop-qp: internal error ({type(exc).__name__}: {exc}); this is a bug in coop_qp, "
        f"please report it on the coop_qp issue tracker with the command line; {where}.",
        sys.stderr,
    )
    return EXIT_INTERNAL


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (see ``EXIT_CODES_HELP``).

    Every error of coop_qp becomes one line naming what is wrong and exit code 2; anything
    else is a bug: exit code 3, with the traceback saved to a file. argparse's own usage
    errors also exit with 2. SIGTERM ends a command as Ctrl-C does (exit 130).
    """
    with sigterm_as_interrupt():
        return _main(argv)


def _main(argv: Sequence[str] | None) -> int:
    try:
        try:
            args = build_parser().parse_args(argv)
        except SystemExit:
            raise  # argparse: --help, --version (0) and usage errors (2)
        try:
            return int(args.func(args))
        except SystemExit as exc:  # not argparse's: code run by the command called sys.exit
            return _internal_error(
                RuntimeError(f"code run by the command called sys.exit({exc.code!r})")
            )
    except CoopQPError as exc:
        say(f"coop-qp: error: {exc}", sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        say("coop-qp: interrupted", sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        silence(sys.stdout)
        return EXIT_BROKEN_PIPE
    except SystemExit:
        raise
    except Exception as exc:
        return _internal_error(exc)


if __name__ == "__main__":
    sys.exit(main())
