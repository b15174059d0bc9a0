"""``--seed`` on the command line: it reaches the run and its ``--json``; a bad one exits 2."""

from __future__ import annotations

import json

import pytest

from coop_qp.cli import main
from coop_qp.scenario.task_file import find_task


@pytest.mark.parametrize("command", ["run", "compare", "sweep", "stress"])
def test_bad_seed_exits_2(command, capsys):
    """A negative --seed is refused by every command that takes one, naming the option."""
    argv = {
        "run": ["run", "--seed", "-3"],
        "compare": ["compare", "--seed", "-3"],
        "sweep": ["sweep", "two_panda_box", "object.mass", "1,2", "--out", "x", "--seed", "-3"],
        "stress": ["stress", "two_panda_box", "--vary", "object.mass=1:2", "--seed", "-3"],
    }[command]
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert "argument --seed: must be zero or positive, got -3" in capsys.readouterr().err


@pytest.mark.slow
def test_run_seed_reaches_the_json(tmp_path):
    """'coop-qp run --seed 8' on a task with [perturbations] writes seed 8 and the drawn
    belief under 'perturbations' in --json."""
    text = find_task("two_panda_box").read_text()
    task = tmp_path / "t.toml"
    task.write_text(text + "\n[perturbations]\nseed = 1\nobject_mass_error = 0.1\n")
    out = tmp_path / "m.json"
    assert (
        main(["run", str(task), "--duration", "0.05", "-q", "--seed", "8", "--json", str(out)]) == 0
    )
    p = json.loads(out.read_text())["perturbations"]
    assert p["seed"] == 8 and p["params"]["seed"] == 8
    assert p["drawn"]["belief"]["mass"] != 2.0


def test_sweep_varies_a_perturbation_the_task_leaves_out():
    """A numeric perturbations.NAME that a task does not set can be swept (from its default,
    zero); a non-numeric or unknown one is refused, naming the field."""
    from coop_qp.exceptions import ScenarioError
    from coop_qp.studies.sweep import check_field, load_task_data, override

    path, data = load_task_data("two_panda_box")
    check_field(data, "perturbations.latency_ticks", path)
    out = override(data, "perturbations.torque_bandwidth_hz", 50.0, path)
    assert out["perturbations"] == {"torque_bandwidth_hz": 50.0}
    assert "perturbations" not in data
    assert override(data, "perturbations.latency_ticks", 3.0, path)["perturbations"] == {
        "latency_ticks": 3
    }
    for bad in ("perturbations.velocity_from", "perturbations.latncy_ticks"):
        with pytest.raises(ScenarioError, match="field 'perturbations': no such field to sweep"):
            check_field(data, bad, path)
