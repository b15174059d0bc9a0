"""The coop-qp command line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from coop_qp.cli import main


def test_run_writes_metrics_json(tmp_path, capsys):
    """'coop-qp run --json' prints a summary and writes every metric key the issue lists."""
    out = tmp_path / "m.json"
    code = main(
        [
            "run",
            "two_panda_box",
            "--duration",
            "0.3",
            "-q",
            "--json",
            str(out),
            "--save",
            str(tmp_path / "run.npz"),
        ]
    )
    assert code == 0
    text = capsys.readouterr().out
    assert "object position error" in text and "peak |tau|/limit" in text
    metrics = json.loads(out.read_text())
    for key in [
        "task",
        "controller",
        "allocator",
        "status",
        "ticks",
        "position_error_rms_m",
        "position_error_max_m",
        "orientation_error_max_rad",
        "internal_force_rms_N",
        "internal_torque_rms_Nm",
        "peak_torque_ratio",
        "saturated_ticks",
        "tick_time_median_us",
        "tick_time_p99_us",
        "arms",
    ]:
        assert key in metrics
    assert metrics["ticks"] == 300 and metrics["status"] == "ok"
    assert set(metrics["arms"]) == {"left", "right"}
    assert {"peak_torque_ratio", "rms_torque_ratio"} <= set(metrics["arms"]["left"])
    assert (tmp_path / "run.npz").is_file()


def test_run_overrides_the_allocator(capsys):
    """--allocator replaces the task's allocator."""
    assert main(["run", "--duration", "0.05", "-q", "--allocator", "equal"]) == 0
    assert "allocator equal" in capsys.readouterr().out


def test_errors_are_one_line_and_exit_2(capsys):
    """A bad task or allocator gives 'coop-qp: error: ...' on stderr and exit code 2."""
    assert main(["run", "no_such_task"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("coop-qp: error: no_such_task: no such task file.")
    assert main(["run", "--allocator", "gamma", "--duration", "0.01"]) == 2
    assert "unknown allocator 'gamma'" in capsys.readouterr().err


def test_listing_commands(capsys):
    """'coop-qp robots' and 'coop-qp tasks' list what ships."""
    assert main(["robots"]) == 0
    assert "xarm7" in capsys.readouterr().out
    assert main(["tasks"]) == 0
    assert "two_panda_box" in capsys.readouterr().out


@pytest.mark.slow
def test_console_script_is_installed():
    """The 'coop-qp' entry point runs as a program."""
    res = subprocess.run(
        [sys.executable, "-m", "coop_qp.cli", "robots"], capture_output=True, text=True, check=False
    )
    assert res.returncode == 0 and "panda" in res.stdout


def test_run_json_dash_writes_the_json_alone_to_stdout(capsys):
    """'run --json -' writes the metrics (with the internal-wrench peaks) to stdout as strict
    JSON, the summary to stderr, like compare and stress."""
    code = main(["run", "two_panda_box", "--duration", "0.05", "-q", "--json", "-"])
    assert code == 0
    captured = capsys.readouterr()
    metrics = json.loads(captured.out)
    assert metrics["ticks"] == 50 and metrics["status"] == "ok"
    assert metrics["internal_force_max_N"] >= metrics["internal_force_rms_N"] > 0.0
    assert metrics["internal_torque_max_Nm"] >= metrics["internal_torque_rms_Nm"] > 0.0
    assert "object position error" in captured.err
    assert not (Path("-")).exists()


def test_help_lists_every_status(capsys):
    """--help lists every run status with its meaning (grasp_lost and bound_exceeded too)."""
    from coop_qp.status import RunStatus

    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = capsys.readouterr().out
    for status in RunStatus:
        assert f"\n  {status.value} " in text
    assert "slides on its friction limit" in text


def test_version_and_help_list_the_registries(capsys):
    """--version prints the package version; --help lists every registered name and param."""
    from coop_qp import __version__
    from coop_qp.allocators.registry import allocator_registry
    from coop_qp.controllers.registry import controller_registry

    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out == f"coop-qp {__version__}\n"
    with pytest.raises(SystemExit):
        main(["--help"])
    text = capsys.readouterr().out
    for name in [*controller_registry(), *allocator_registry()]:
        assert f"\n  {name} " in text
    assert "      kf_p = 0.3  proportional internal-force gain, < 1" in text
    assert "      torques = 'eliminated'" in text
    assert "  2    bad input: a task or robot file, an option, an output path, a run log" in text


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--duration", "0"], "--duration: the duration must be positive and finite [s], got 0.0."),
        (
            ["--duration", "nan"],
            "--duration: the duration must be positive and finite [s], got nan.",
        ),
        (
            ["--duration", "-1"],
            "--duration: the duration must be positive and finite [s], got -1.0.",
        ),
        (
            ["--duration", "1e-5"],
            "--duration: a duration of 1e-05 s is shorter than one step of 0.001 s; give at "
            "least 0.001 s.",
        ),
        (
            ["--duration", "1e7"],
            "--duration: 10000000.0 s at a step of 0.001 s is 10,000,000,000 ticks; at most "
            "1,000,000 fit in the run log (about 1 GB). Shorten the duration or lengthen the step.",
        ),
        (
            ["--controller", "bogus"],
            "--controller: unknown controller 'bogus'. Known: adaptive, augmented_object, qp, "
            "qp_minimax.",
        ),
        (
            ["three_arm_box", "--controller", "adaptive"],
            "--controller: the 'adaptive' controller handles at most 2 arms, task "
            "'three_arm_box' has 3; choose another controller.",
        ),
        (
            ["--allocator", "alhpa"],
            "--allocator: unknown allocator 'alhpa'. Known: alpha, alpha_load, equal, "
            "min_torque, non_squeezing, pinv, qp, qp_minimax. Did you mean 'alpha'?",
        ),
        (
            ["--controller", "qp", "--allocator", "equal"],
            "--allocator: controller 'qp' does not use an allocator, so allocator 'equal' would "
            "be ignored. Controllers that use one: augmented_object. Drop the allocator, or "
            "choose one of those controllers.",
        ),
    ],
)
def test_bad_options_exit_2_with_the_option_named(argv, message, capsys):
    """A bad option is named as the option (not as a task field), exit code 2."""
    assert main(["run", "-q", *argv]) == 2
    assert capsys.readouterr().err == f"coop-qp: error: {message}\n"


def test_output_paths_are_checked_before_the_run(tmp_path, capsys, monkeypatch):
    """A folder, a path under a file: exit 2 naming the option, before anything is simulated."""
    import coop_qp.api

    def no_run(*args, **kwargs):
        raise AssertionError("simulated despite a bad output path")

    monkeypatch.setattr(coop_qp.api, "run", no_run)
    a_file = tmp_path / "f.txt"
    a_file.write_text("x")
    cases = [
        (["--json", str(tmp_path)], f"--json {tmp_path}: is a folder; give a file name inside it."),
        (
            ["--save", str(a_file / "run.npz")],
            f"--save {a_file / 'run.npz'}: lies under {a_file}, which is a file.",
        ),
        (["--plot", str(a_file)], f"--plot {a_file}: is a file; give a folder."),
        (
            ["--json", str(tmp_path / "ok.json"), "--html", str(a_file / "x.html")],
            f"--html {a_file / 'x.html'}: lies under {a_file}, which is a file.",
        ),
    ]
    for argv, message in cases:
        assert main(["run", "-q", *argv]) == 2
        assert capsys.readouterr().err == f"coop-qp: error: {message}\n"
    assert main(["replay", str(a_file), "--html", str(tmp_path)]) == 2
    assert "--html" in capsys.readouterr().err


def test_metrics_json_has_null_not_nan(tmp_path):
    """Non-finite metrics are written as null: the file is strict JSON."""
    from coop_qp.cli import write_json

    path = tmp_path / "m.json"
    write_json(path, {"a": float("nan"), "b": [1.0, float("inf")], "c": 2})
    text = path.read_text()
    assert json.loads(text) == {"a": None, "b": [1.0, None], "c": 2}
    assert "NaN" not in text and "Infinity" not in text


def test_internal_error_exit_3_with_saved_traceback(monkeypatch, capsys, tmp_path):
    """A bug (not a CoopQPError) exits 3 with one line asking for a report and a traceback file."""
    import coop_qp.cli as cli

    def broken(args):
        raise ZeroDivisionError("boom")

    monkeypatch.setattr(cli, "_cmd_tasks", broken)
    monkeypatch.setattr(cli.tempfile, "gettempdir", lambda: str(tmp_path))
    assert main(["tasks"]) == 3
    err = capsys.readouterr().err
    assert err.startswith("coop-qp: internal error (ZeroDivisionError: boom); this is a bug")
    assert err.count("\n") == 1
    saved = list(tmp_path.glob("coop_qp-crash-*.txt"))
    assert len(saved) == 1 and str(saved[0]) in err
    assert 'raise ZeroDivisionError("boom")' in saved[0].read_text()


def test_broken_pipe_is_quiet():
    """'coop-qp tasks | head -1': no traceback on stderr."""
    proc = subprocess.run(
        f"{sys.executable} -m coop_qp.cli tasks | head -c 10",
        shell=True,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert "Traceback" not in proc.stderr and "BrokenPipe" not in proc.stderr
    assert len(proc.stdout) == 10


def test_robots_lists_the_good_and_names_the_broken(tmp_path, monkeypatch, capsys):
    """A broken robot file does not hide the others: listed, the broken one named, exit 2."""
    (tmp_path / "bad.toml").write_text(
        'urdf = "x.urdf"\nend_effector = "e"\nhome = [0.0]\nlimits = 5\n'
    )
    monkeypatch.setenv("COOP_QP_ROBOT_PATH", str(tmp_path))
    assert main(["robots"]) == 2
    captured = capsys.readouterr()
    assert "\npanda " in captured.out and "\nur5 " in captured.out
    assert captured.err == (
        f"coop-qp: broken robot file bad: {tmp_path / 'bad.toml'}: field 'limits': must be a "
        "table [limits] with any of ['position_lower', 'position_upper', 'torque', "
        "'velocity'], got 5.\n"
    )


def _hostile_task(tmp_path: Any, name: str = "evil") -> Any:
    """The default task with a name full of terminal escapes."""
    from pathlib import Path

    from coop_qp.scenario.task_file import find_task

    text = find_task("two_panda_box").read_text(encoding="utf-8")
    hostile = "\\u001b]52;c;ZXZpbA==\\u0007\\u001b[2J\\rtask ok\\nforged"
    assert text.startswith('name = "two_panda_box"')
    path = Path(tmp_path) / f"{name}.toml"
    path.write_text(text.replace("two_panda_box", hostile, 1), encoding="utf-8")
    return path


def test_names_from_files_are_printed_with_their_controls_escaped(tmp_path, capsys):
    """A task whose name carries OSC 52, a screen clear, CR and LF prints them as escapes:
    no ESC, BEL or CR reaches the terminal and no line is forged; an unknown key with an
    escape in its name is escaped in the error too."""
    task = _hostile_task(tmp_path)
    assert main(["run", str(task), "--duration", "0.005", "-q"]) == 0
    out = capsys.readouterr().out
    assert not set(out) & {"\x1b", "\x07", "\r"}
    assert out.splitlines()[0].startswith(
        "task \\x1b]52;c;ZXZpbA==\\x07\\x1b[2J\\x0dtask ok\\x0aforged: controller"
    )
    bad = tmp_path / "key.toml"
    bad.write_text(task.read_text() + '\n"\\u001b[2Jx" = 1\n', encoding="utf-8")
    assert main(["run", str(bad), "--duration", "0.005", "-q"]) == 2
    err = capsys.readouterr().err
    assert "\x1b" not in err and "field 'controller.\\x1b[2Jx': unknown field" in err


def test_no_output_may_overwrite_an_input_or_another_output(tmp_path, capsys):
    """--json onto the task, --out onto the task or a foreign file, the store as --json,
    replay's --html onto its log, two outputs on one file: refused before anything runs,
    naming both, and every file unchanged."""
    import shutil

    from coop_qp.scenario.task_file import find_task

    task = tmp_path / "task.toml"
    shutil.copy(find_task("two_panda_box"), task)
    notes = tmp_path / "notes.txt"
    notes.write_text("my notes\nlast line")
    log = tmp_path / "run.npz"
    log.write_bytes(b"not read")
    store = tmp_path / "s.jsonl"
    before = {p: p.read_bytes() for p in (task, notes, log)}
    cases = [
        (["run", str(task), "--json", str(task)], "--json"),
        (
            ["run", str(task), "--json", f"{tmp_path}/x.npz", "--save", f"{tmp_path}/x.npz"],
            "--save",
        ),
        (["sweep", str(task), "object.mass", "1,2", "--out", str(task)], "--out"),
        (
            [
                "stress",
                str(task),
                "--vary",
                "object.mass=1:2",
                "--out",
                str(store),
                "--json",
                str(store),
            ],
            "--json",
        ),  # fmt: skip
        (["replay", str(log), "--html", str(log)], "--html"),
    ]
    for argv, option in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert f"coop-qp: error: {option} " in err and "is the same file as" in err, err
    assert main(["sweep", str(task), "object.mass", "1,2", "--out", str(notes)]) == 2
    assert "is not a run store of coop_qp" in capsys.readouterr().err
    assert {p: p.read_bytes() for p in before} == before
    assert not store.exists()


def test_empty_outputs_and_empty_name_lists_are_errors(capsys):
    """--json '' and --html '' are refused (they did nothing); --allocators , is not 'all'."""
    for argv in (
        ["run", "--json", "", "--duration", "0.005"],
        ["run", "--html", "", "--duration", "0.005"],
        ["compare", "--allocators", ",", "--duration", "0.005"],
    ):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert "is empty" in err or "has an empty name" in err, err


def test_a_local_file_shadowing_a_shipped_task_is_named(tmp_path, monkeypatch, capsys):
    """A file called two_panda_box in the current folder is used, and the CLI says so."""
    from coop_qp.scenario.task_file import find_task

    monkeypatch.chdir(tmp_path)
    (tmp_path / "two_panda_box").write_text(find_task("two_panda_box").read_text())
    assert main(["run", "two_panda_box", "--duration", "0.005", "-q"]) == 0
    err = capsys.readouterr().err
    assert "task two_panda_box: using the file two_panda_box, not the shipped task" in err


def test_a_sweep_whose_every_point_is_invalid_exits_2(tmp_path, capsys):
    """Every point refused (masses 0 and -1): exit 2 with the first reason, not 0."""
    out = tmp_path / "s.jsonl"
    assert main(["sweep", "two_panda_box", "object.mass", "0,-1", "--out", str(out), "-q"]) == 2
    err = capsys.readouterr().err
    assert "every one of the 2 runs is invalid" in err and "object.mass" in err


OPTION_VALUES = ["", ",", "-", "0", "-1", "1e9", "1e-15", "nan", "inf", "2.5", "x",
                 "\x1b[2J", "alpha,,equal", "object.mass=1:2", "object.mass=2:1", "a:b:c",
                 "1:2:1e9", "/dev/null", "ucx://host:1", "tls://host:1"]  # fmt: skip
COMMAND_OPTIONS = {
    "run": ["--controller", "--allocator", "--duration", "--json", "--save", "--html"],
    "compare": [
        "--allocators",
        "--controllers",
        "--duration",
        "--json",
        "--max-position-error",
        "--max-torque-ratio",
    ],  # fmt: skip
    "sweep": ["--out", "--allocators", "--workers", "--duration", "--cluster"],
    "stress": [
        "--vary",
        "--tol",
        "--grid",
        "--workers",
        "--out",
        "--json",
        "--cluster",
        "--direction",
    ],  # fmt: skip
    "replay": ["--html"],
    "robots": ["--check", "--states", "--seed"],
}


@settings(
    max_examples=100,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(data=st.data())
def test_any_option_values_end_with_exit_0_1_or_2_never_3(tmp_path, monkeypatch, data):
    """Fuzzed option values on every command: a usage error (argparse, exit 2) or the
    package's own error; never exit 3, a traceback or a hang. Runs that would start are
    replaced by one that raises the package's error, so only the checks are exercised."""
    from coop_qp import api
    from coop_qp.exceptions import OptionError
    from coop_qp.simulation import model_check
    from coop_qp.studies import compare as compare_module

    def not_run(*args: Any, **kwargs: Any) -> Any:
        raise OptionError("fuzz", "the run itself is not part of this test")

    monkeypatch.setattr(api, "run", not_run)
    monkeypatch.setattr(compare_module, "run", not_run)
    monkeypatch.setattr(model_check, "check_robot", not_run)
    monkeypatch.chdir(tmp_path)
    command = data.draw(st.sampled_from(sorted(COMMAND_OPTIONS)))
    argv = [command]
    if command in ("sweep", "stress"):
        argv.append("two_panda_box")
    if command == "sweep":
        argv += ["object.mass", data.draw(st.sampled_from(["1,2", "1:2:3", *OPTION_VALUES]))]
    if command == "replay":
        argv.append(data.draw(st.sampled_from(["run.npz", "/dev/null", ""])))
    for option in data.draw(st.lists(st.sampled_from(COMMAND_OPTIONS[command]), max_size=3)):
        argv += [option, data.draw(st.sampled_from(OPTION_VALUES))]
    if command in ("run", "compare", "sweep", "stress"):
        argv.append("-q")
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse: a usage error, or --help
        code = exc.code if isinstance(exc.code, int) else 2
    assert code in (0, 1, 2), argv
    assert not (tmp_path / "two_panda_box.toml").exists()


def test_set_overrides_a_task_field_and_is_recorded(tmp_path, capsys):
    """--set FIELD=VALUE (repeatable, TOML values) changes the task and lands in the provenance;
    the task and robot files read are named in the output."""
    out = tmp_path / "m.json"
    code = main(
        ["run", "--duration", "0.02", "-q", "--json", str(out), "--set", "object.mass=2.5"]
        + ["--set", "controller.allocator=equal", "--set", "trajectory.time=1.5"]
    )
    assert code == 0
    metrics = json.loads(out.read_text())
    assert metrics["allocator"] == "equal"
    assert metrics["provenance"]["overrides"] == {
        "object.mass": 2.5,
        "controller.allocator": "equal",
        "trajectory.time": 1.5,
    }
    out = capsys.readouterr().out
    assert "  task file " in out and "two_panda_box.toml; robots panda from " in out


@pytest.mark.parametrize(
    "command",
    [
        ["run"],
        ["compare"],
        ["sweep", "two_panda_box", "object.com.0", "0,0.01", "--out", "OUT"],
        ["stress", "two_panda_box", "--vary", "object.com.0=0:0.01", "--out", "OUT"],
    ],
)
def test_set_is_validated_like_the_task_file_on_every_command(tmp_path, capsys, command):
    """A bad --set value is bad input (exit 2) on run, compare, sweep and stress, with the
    task-file reader's message and the override named, before anything runs."""
    argv = [str(tmp_path / "s.jsonl") if a == "OUT" else a for a in command]
    assert main([*argv, "--set", "object.mass=-1", "-q"]) == 2
    err = capsys.readouterr().err
    assert (
        "field 'object.mass': must be positive [kg], got -1. (with the overrides object.mass = -1)"
        in err
    )
    assert not (tmp_path / "s.jsonl").exists()


def test_an_option_whose_extra_is_missing_names_the_extra(monkeypatch, capsys, tmp_path):
    """Without matplotlib, --plot is bad input naming coop_qp[plots]; without meshcat, --html
    names coop_qp[viewer]; both before anything runs."""
    import importlib.util

    real = importlib.util.find_spec
    missing = {"matplotlib", "meshcat"}
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name in missing else real(name, *a)
    )
    assert main(["run", "-q", "--plot", str(tmp_path / "p")]) == 2
    assert '--plot needs matplotlib, which is not installed: pip install "coop_qp[plots]"' in (
        capsys.readouterr().err
    )
    assert main(["run", "-q", "--html", str(tmp_path / "r.html")]) == 2
    assert 'pip install "coop_qp[viewer]"' in capsys.readouterr().err
    assert main(["compare", "-q", "--plot", str(tmp_path / "p")]) == 2
    assert not (tmp_path / "p").exists()


def test_the_replay_page_shows_the_runs_status_not_the_runners(tmp_path):
    """A run that ends saturated (a tight torque_ratio_max) writes a replay whose legend says
    saturated, as the summary and the exit code do, not the runner's 'ok'."""
    page = tmp_path / "run.html"
    code = main(
        ["run", "--duration", "0.02", "-q", "--html", str(page)]
        + ["--set", "limits.torque_ratio_max=0.2"]
    )
    assert code == 1
    assert "status: saturated" in page.read_text(encoding="utf-8")


def test_run_says_in_one_line_when_the_ticks_were_not_compiled(tmp_path, capsys):
    """'coop-qp run' is silent about the path when every tick was compiled, and prints one
    line (why, what it cost) when the reference code ran; --json records the path."""
    from coop_qp.kernels import JIT

    out = tmp_path / "m.json"
    assert main(["run", "two_panda_box", "--duration", "0.05", "-q", "--json", str(out)]) == 0
    captured = capsys.readouterr()
    metrics = json.loads(out.read_text())
    if JIT:
        assert "no compiled path" not in captured.err and "reference code" not in captured.err
        assert metrics["fast_path"] == "augmented_object" and metrics["reference_ticks"] == 0
        assert "compiled (augmented_object)" in captured.out
    code = main(["run", "two_panda_pads", "--controller", "qp_minimax", "--duration", "0.05",
                 "-q", "--json", str(out)])  # fmt: skip
    assert code == 0
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if "no compiled path ran" in line]
    assert len(lines) == 1 and "us a tick (median) over 50 ticks" in lines[0]
    metrics = json.loads(out.read_text())
    assert metrics["fast_path"] is None and metrics["reference_ticks"] == 50
    assert "reference code" in captured.out


def test_run_without_compiled_kernels_says_so(tmp_path):
    """With COOP_QP_NO_JIT=1 the run's line says that the kernels are not compiled, and why."""
    import os

    res = subprocess.run(
        [sys.executable, "-m", "coop_qp.cli", "run", "--duration", "0.02", "-q"],
        capture_output=True,
        text=True,
        env={**os.environ, "COOP_QP_NO_JIT": "1"},
        check=False,
    )
    assert res.returncode == 0, res.stderr
    assert (
        "coop-qp: no compiled path ran: the kernels are not compiled (COOP_QP_NO_JIT=1 is set)"
        in res.stderr
    )


def test_a_saved_log_replays_with_the_runs_status_not_the_runners(tmp_path):
    """``run --save`` then ``replay RUN.npz``: the saturated run (a tight torque_ratio_max),
    whose runner ended 'ok', is replayed with the legend 'saturated', and the saved log
    loads with that status."""
    from coop_qp.simulation.log import RunLog

    saved, page = tmp_path / "run.npz", tmp_path / "replay.html"
    code = main(
        ["run", "--duration", "0.02", "-q", "--save", str(saved)]
        + ["--set", "limits.torque_ratio_max=0.2"]
    )
    assert code == 1
    assert RunLog.load(saved).status == "saturated"
    assert main(["replay", str(saved), "--html", str(page)]) == 0
    text = page.read_text(encoding="utf-8")
    assert "status: saturated" in text and "status: ok" not in text
