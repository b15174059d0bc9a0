"""The coop-qp command line."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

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
