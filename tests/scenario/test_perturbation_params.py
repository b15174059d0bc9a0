"""``[perturbations]``: parsed once into a checked record; every bad value names the file, the
field and what is allowed; an absent or all-zero table is no perturbation."""

from __future__ import annotations

import tomllib

import pytest

from coop_qp.exceptions import ScenarioError
from coop_qp.scenario.perturbations import Perturbations, VelocitySource
from coop_qp.scenario.task_file import find_task, parse_scenario


def _parse(table: object):
    data = tomllib.loads(find_task("two_panda_box").read_text())
    data["perturbations"] = table
    return parse_scenario(data, "t.toml").perturbations


def test_absent_and_zero_tables_are_inactive():
    """No table, an empty one and one with every model at zero (any seed) are not active."""
    data = tomllib.loads(find_task("two_panda_box").read_text())
    assert not parse_scenario(data, "t.toml").perturbations.active
    assert not _parse({}).active
    zero = {
        "seed": 9,
        "object_mass_error": 0.0,
        "latency_ticks": 0,
        "control_period_ticks": 1,
        "torque_bandwidth_hz": 0.0,
        "velocity_from": "measured",
        "pushes": [],
    }
    assert not _parse(zero).active


def test_every_field_parses():
    """Each field reaches the record with its type; any non-zero model is active."""
    p = _parse(
        {
            "seed": 3,
            "latency_ticks": 2,
            "velocity_from": "difference",
            "velocity_filter_hz": 150.0,
            "pushes": [{"at_s": 1.0, "duration_s": 0.1, "force_N": [5, 0, 0]}],
        }
    )
    assert p.seed == 3 and p.latency_ticks == 2 and p.active
    assert p.velocity_from is VelocitySource.DIFFERENCE
    assert p.pushes[0].force_N.tolist() == [5.0, 0.0, 0.0]
    assert p.pushes[0].point.tolist() == [0.0, 0.0, 0.0]
    for name in ("object_mass_error", "link_mass_error", "joint_position_noise", "torque_noise"):
        assert _parse({name: 0.01}).active


@pytest.mark.parametrize(
    ("table", "message"),
    [
        (
            {"latncy_ticks": 1},
            "t.toml: field 'perturbations.latncy_ticks': unknown field. Did you mean "
            "'latency_ticks'?",
        ),
        (
            {"latency_ticks": 1.5},
            "t.toml: field 'perturbations.latency_ticks': must be an integer, got 1.5.",
        ),
        (
            {"joint_position_noise": -1e-3},
            "t.toml: field 'perturbations.joint_position_noise': must be zero or positive "
            "[rad], got -0.001.",
        ),
        (
            {"velocity_from": "encoder"},
            "t.toml: field 'perturbations.velocity_from': got 'encoder'; allowed: "
            "'measured', 'difference'.",
        ),
        (
            {"object_mass_error": 0.5},
            "t.toml: field 'perturbations': 'object_mass_error' is a relative std of at most 0.3",
        ),
        (
            {"velocity_from": "difference", "joint_velocity_noise": 0.01},
            "'joint_velocity_noise' applies to measured velocities",
        ),
        (
            {"velocity_filter_hz": 100.0},
            "'velocity_filter_hz' filters the difference of positions",
        ),
        (
            {"pushes": [{"at_s": 1.0}]},
            "t.toml: field 'perturbations.pushes[0].duration_s': required field is missing.",
        ),
        (
            {"pushes": [{"at_s": 1.0, "duration_s": 0.1, "point": [0.5, 0, 0]}]},
            "t.toml: field 'perturbations.pushes[0].point': must lie on or inside the box",
        ),
        (
            {"pushes": [{"at_s": 1.0, "duration_s": 0.1, "force": [1, 0, 0]}]},
            "t.toml: field 'perturbations.pushes[0].force': unknown field. Did you mean 'force_N'?",
        ),
        ({"pushes": {"at_s": 1.0}}, "must be a list of tables [[perturbations.pushes]]"),
        ("fast", "t.toml: field 'perturbations': must be a table, got 'fast'."),
    ],
)
def test_bad_values_name_the_field(table, message):
    """Each bad value is a ScenarioError naming the file, the field and what is allowed."""
    with pytest.raises(ScenarioError) as err:
        _parse(table)
    assert message in str(err.value)


def test_with_seed():
    """with_seed replaces the seed only, and refuses a negative or non-integer one."""
    p = Perturbations(latency_ticks=2)
    assert p.with_seed(7) == Perturbations(seed=7, latency_ticks=2)
    assert p.with_seed(None) is p
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match="a seed is a non-negative integer"):
            p.with_seed(bad)  # type: ignore[arg-type]
