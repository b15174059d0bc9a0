"""coop-qp compare, sweep and stress on the command line: names and paths checked first."""

from __future__ import annotations

import json

import pytest

from coop_qp.cli import main


def test_compare_checks_every_name_before_running(capsys):
    """A bogus allocator at the end of the list: exit 2, nothing ran."""
    assert main(["compare", "two_panda_box", "--allocators", "alpha,equal,bogus"]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.startswith(
        "coop-qp: error: unknown allocator 'bogus'. Known: alpha, alpha_load, equal"
    )


@pytest.mark.parametrize("command", ["compare", "stress", "sweep"])
def test_a_bad_duration_is_refused_before_any_run(command, tmp_path, capsys):
    """--duration -3 is named once, exit 2, instead of one invalid run per strategy."""
    args = {
        "compare": ["compare", "two_panda_box"],
        "stress": ["stress", "two_panda_box", "--vary", "object.mass=1:2"],
        "sweep": ["sweep", "two_panda_box", "object.mass", "1,2"],
    }[command]
    out_file = ["--out", str(tmp_path / "runs.jsonl")] if command != "compare" else []
    assert main([*args, *out_file, "--duration", "-3", "-q"]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert (
        err == "coop-qp: error: duration: the duration must be positive and finite [s], got -3.0.\n"
    )
    assert not (tmp_path / "runs.jsonl").exists() or not (tmp_path / "runs.jsonl").read_text()


@pytest.mark.slow
def test_an_unreachable_cluster_is_named(capsys):
    """--cluster with no scheduler behind it: a message with the address and what to start."""
    argv = ["stress", "two_panda_box", "--vary", "object.mass=1:2", "--allocators", "alpha"]
    assert main([*argv, "--cluster", "tcp://127.0.0.1:9", "-q"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(
        "coop-qp: error: --cluster: cannot reach a Dask scheduler at 'tcp://127.0.0.1:9' within 10 s"
    )
    assert "Start one ('dask scheduler'" in err


def test_compare_checks_output_paths_before_running(tmp_path, capsys):
    """--json naming a folder is refused before any simulation."""
    assert main(["compare", "--json", str(tmp_path), "--duration", "0.01"]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err == f"coop-qp: error: --json {tmp_path}: is a folder; give a file name inside it.\n"


def test_compare_writes_json_to_stdout_and_plots(tmp_path, capsys):
    """--json - writes the list of run metrics on stdout (table on stderr); --plot writes
    the comparison figures, named with the strategy."""
    code = main(
        [
            "compare",
            "two_panda_box",
            "--allocators",
            "alpha,equal",
            "--duration",
            "0.05",
            "-q",
            "--json",
            "-",
            "--plot",
            str(tmp_path / "p"),
        ]
    )
    out, err = capsys.readouterr()
    assert code == 0
    rows = json.loads(out)
    assert [r["strategy"] for r in rows] == ["alpha", "equal"]
    assert all(r["status"] == "ok" and r["ticks"] == 50 for r in rows)
    assert "strategy" in err and "peak tau" in err
    names = sorted(p.name for p in (tmp_path / "p").iterdir())
    assert "two_panda_box_compare_shares.png" in names
    assert {"two_panda_box_alpha.png", "two_panda_box_equal.png"} <= set(names)


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ("1:6", "values '1:6': a:b:n needs three parts (from:to:count), e.g. 1:6:6."),
        ("1:6:2.5", "values '1:6:2.5': the count 2.5 must be a whole number from 2 to 100000."),
    ],
)
def test_sweep_bad_values_exit_2(tmp_path, capsys, values, message):
    """Malformed values: one-line error, exit 2."""
    code = main(["sweep", "two_panda_box", "object.mass", values, "--out", str(tmp_path / "s")])
    assert code == 2
    assert capsys.readouterr().err == f"coop-qp: error: {message}\n"


def test_sweep_bad_field_exits_2(tmp_path, capsys):
    """An index out of range names the field and the length."""
    code = main(
        ["sweep", "two_panda_box", "robots.0.base.xyz.7", "1,2", "--out", str(tmp_path / "s")]
    )
    assert code == 2
    assert "field 'robots.0.base.xyz.7': index 7 is out of range" in capsys.readouterr().err


def test_stress_grid_writes_json_and_plot(tmp_path, capsys):
    """A two-value grid in this process: the JSON has field, limits, bound_by and runs, and
    the figure is written."""
    out = tmp_path / "stress.json"
    code = main(
        [
            "stress",
            "two_panda_box",
            "--vary",
            "object.mass=1:3",
            "--grid",
            "2",
            "--allocators",
            "alpha",
            "--duration",
            "0.05",
            "--workers",
            "1",
            "-q",
            "--out",
            str(tmp_path / "runs.jsonl"),
            "--json",
            str(out),
            "--plot",
            str(tmp_path / "p"),
        ]
    )
    assert code == 0
    data = json.loads(out.read_text())
    assert data["field"] == "object.mass" and data["limits"] == {"alpha": 3.0}
    assert data["bound_by"] == {"alpha": "none"} and len(data["runs"]) == 2
    assert (tmp_path / "p" / "two_panda_box_stress_object.mass.png").is_file()
    assert "largest ok object.mass" in capsys.readouterr().out


def test_stress_bad_range_exits_2(capsys):
    """--vary without a range is refused with an example."""
    assert main(["stress", "two_panda_box", "--vary", "object.mass"]) == 2
    assert capsys.readouterr().err == (
        "coop-qp: error: --vary 'object.mass': give FIELD=LO:HI, e.g. object.mass=1:12.\n"
    )


def test_python_compare_returns_rows_and_a_frame():
    """coop_qp.compare: one row per strategy; the non-squeezing split leaves less internal
    force in MuJoCo's welds than alpha once the box moves; to_frame() has a row each."""
    import coop_qp

    result = coop_qp.compare("two_panda_box", allocators=["alpha", "non_squeezing"], duration=1.0)
    rows = {r["strategy"]: r for r in result.to_dicts()}
    assert rows["non_squeezing"]["internal_force_rms_N"] < rows["alpha"]["internal_force_rms_N"]
    frame = result.to_frame()
    assert list(frame["strategy"]) == ["alpha", "non_squeezing"]
    assert result.all_ok


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--trials", "4", "--success", "0"], "--success: must be above 0 and at most 1, got 0"),
        (["--trials", "4", "--success", "1.5"], "--success: must be above 0 and at most 1"),
        (["--trials", "0"], "--trials: must be from 1 to 100000, got 0"),
    ],
)
def test_stress_bad_trials_or_success_exit_2(tmp_path, capsys, extra, message):
    """stress --trials/--success out of range: exit 2 naming the option, before any run."""
    store = tmp_path / "s.jsonl"
    argv = ["stress", "two_panda_box", "--vary", "object.mass=1:2", "--out", str(store)]
    with pytest.raises(SystemExit) as info:
        main([*argv, *extra])
    assert info.value.code == 2
    assert message in capsys.readouterr().err
    assert not store.exists()


def test_stress_success_without_trials_exits_2(tmp_path, capsys):
    """--success alone is named: it needs --trials."""
    argv = ["stress", "two_panda_box", "--vary", "object.mass=1:2", "--success", "0.9", "-q"]
    assert main([*argv, "--out", str(tmp_path / "s.jsonl"), "--workers", "1"]) == 2
    assert "needs --trials N" in capsys.readouterr().err


def test_compare_and_sweep_tables_flag_the_runs_that_were_not_compiled(tmp_path):
    """A strategy whose ticks ran the reference code gets a '*' in the tables and a
    footnote with the reason; a fully compiled one gets neither."""
    import coop_qp
    from coop_qp.kernels import JIT
    from coop_qp.metrics import path_footnote, record_compiled

    result = coop_qp.compare("two_panda_pads", controllers=["qp", "qp_minimax"], duration=0.03)
    rows = {r["strategy"]: r for r in result.to_dicts()}
    assert record_compiled(rows["qp_minimax"]) is False  # qp_minimax on pads: not compiled
    assert record_compiled(rows["qp"]) is JIT
    lines = result.table().splitlines()
    assert lines[-1] == path_footnote(result.to_dicts())
    assert lines[-1].startswith("* ticks by the readable reference code, not compiled: ")
    assert [line.endswith("*") for line in lines[2:4]] == [not JIT, True]
    if JIT:
        assert lines[-1].endswith(f"qp_minimax: {rows['qp_minimax']['fast_path_refusal']}")
    assert path_footnote([rows["qp"]] if JIT else []) is None
    assert record_compiled({"status": "invalid"}) is None


def test_the_stress_summary_reports_the_runs_status_not_the_runners(tmp_path, capsys):
    """Every run saturates (a tight --max-torque-ratio; each runner ends 'ok'): the stress
    summary says alpha is not ok at the easy end and bound by 'saturated', and so does the
    store."""
    store = tmp_path / "runs.jsonl"
    argv = ["stress", "two_panda_box", "--vary", "object.mass=1:2", "--grid", "2"]
    argv += ["--allocators", "alpha", "--duration", "0.02", "--max-torque-ratio", "0.2"]
    assert main([*argv, "--workers", "1", "--out", str(store), "-q"]) == 0
    out = capsys.readouterr().out
    (line,) = [x for x in out.splitlines() if x.startswith("alpha ")]
    assert line.split() == ["alpha", "not", "ok", "at", "1", "saturated"]
    assert {json.loads(r)["status"] for r in store.read_text().splitlines()} == {"saturated"}
