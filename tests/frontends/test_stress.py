"""``coop-qp stress``: the search finds thresholds, resumes from the store, and runs in a pool
or a Dask cluster with the same answer as in one process."""

from __future__ import annotations

import importlib.util
from typing import Any

import pytest

import coop_qp
from coop_qp.studies.stress import Direction, stress
from coop_qp.studies.sweep import RunSpec

# Thresholds of a fake physics: a strategy is ok up to this value (inclusive).
THRESHOLD = {"alpha": 3.7, "equal": 2.2}


def fake_run(spec: RunSpec) -> dict[str, Any]:
    """ok at or below the strategy's threshold, else saturated (module level: picklable)."""
    ok = spec.value <= THRESHOLD[spec.strategy]
    return {
        "store_key": spec.key,
        "strategy": spec.strategy,
        "sweep_value": spec.value,
        "status": "ok" if ok else "saturated",
    }


def fake_run_down(spec: RunSpec) -> dict[str, Any]:
    """ok at or above 0.42 (a trajectory time that cannot be too short), else tracking_lost."""
    return {
        "store_key": spec.key,
        "strategy": spec.strategy,
        "sweep_value": spec.value,
        "status": "ok" if spec.value >= 0.42 else "tracking_lost",
    }


def _fake_stress(tmp_path, **kw: Any) -> Any:
    args: dict[str, Any] = {
        "allocators": ["alpha", "equal"],
        "workers": 1,
        "progress": False,
        "run_fn": fake_run,
        "tolerance": 0.01,
    }
    args.update(kw)
    return stress("two_panda_box", "object.mass", 1.0, 10.0, tmp_path / "s.jsonl", **args)


def test_search_finds_each_threshold_within_the_tolerance(tmp_path):
    """Per strategy: the largest ok value is within tol below the true threshold, and the
    criterion that bound it is the status just beyond it."""
    result = _fake_stress(tmp_path)
    for name, threshold in THRESHOLD.items():
        limit = result.limits[name]
        assert limit is not None and threshold - 0.01 <= limit <= threshold
    assert result.bound_by == {"alpha": "saturated", "equal": "saturated"}
    assert result.to_dict()["limits"] == result.limits
    assert set(result.to_dict()) >= {"field", "limits", "bound_by", "runs"}


def test_a_resumed_search_asks_for_the_same_points(tmp_path):
    """The same command again runs nothing: every point comes from the store."""
    first = _fake_stress(tmp_path)
    again = _fake_stress(tmp_path)
    assert again.new == 0 and again.cached == first.new and again.limits == first.limits


def test_direction_down_finds_the_smallest_ok_value(tmp_path):
    """--direction down: ok at the high end, the smallest ok value is found from above."""
    result = stress(
        "two_panda_box",
        "trajectory.time",
        0.1,
        2.0,
        tmp_path / "d.jsonl",
        allocators=["alpha"],
        direction=Direction.DOWN,
        tolerance=0.005,
        workers=1,
        progress=False,
        run_fn=fake_run_down,
    )
    limit = result.limits["alpha"]
    assert limit is not None and 0.42 <= limit <= 0.425
    assert result.bound_by["alpha"] == "tracking_lost"


def test_ends_of_the_range(tmp_path):
    """ok over the whole range: the limit is the hard end, bound by 'none'; not ok at the
    easy end: no limit, bound by that status."""
    ok = stress(
        "two_panda_box",
        "object.mass",
        1.0,
        2.0,
        tmp_path / "a.jsonl",
        allocators=["alpha"],
        workers=1,
        progress=False,
        run_fn=fake_run,
    )
    assert ok.limits == {"alpha": 2.0} and ok.bound_by == {"alpha": "none"}
    never = stress(
        "two_panda_box",
        "object.mass",
        5.0,
        9.0,
        tmp_path / "b.jsonl",
        allocators=["alpha"],
        workers=1,
        progress=False,
        run_fn=fake_run,
    )
    assert never.limits == {"alpha": None} and never.bound_by == {"alpha": "saturated"}
    assert "not ok at 5" in never.table()


def test_grid_records_every_value(tmp_path):
    """--grid N evaluates N evenly spaced values per strategy and reads the limit off them."""
    result = _fake_stress(tmp_path, grid=10)
    assert len(result.runs) == 20
    assert result.limits == {"alpha": 3.0, "equal": 2.0}
    assert len(result.to_frame()) == 20


@pytest.mark.slow
def test_real_stress_in_a_pool_agrees_with_direct_runs(tmp_path):
    """Two Pandas, mass up, 2 worker processes: the run at the limit is ok and the run one
    tolerance beyond it has the status that bound it, when run directly with coop_qp.run."""
    result = coop_qp.stress(
        "two_panda_box",
        "object.mass",
        2.0,
        20.0,
        tmp_path / "s.jsonl",
        allocators=["equal"],
        duration=0.4,
        tolerance=1.0,
        workers=2,
        progress=False,
    )
    limit = result.limits["equal"]
    assert limit is not None and 2.0 < limit < 20.0
    failing = min(r["sweep_value"] for r in result.runs if r["status"] != "ok")
    assert failing - limit <= 1.0
    sc = coop_qp.load_scenario("two_panda_box")
    from dataclasses import replace

    def direct(mass: float) -> str:
        obj = sc.object
        inertial = replace(obj.inertial, mass=mass, inertia=obj.inertial.inertia * mass / obj.mass)
        scenario = replace(sc, object=replace(obj, inertial=inertial), belief=inertial)
        return coop_qp.run(scenario, allocator="equal", duration=0.4).metrics.status

    assert direct(limit) == "ok"
    assert direct(failing) == result.bound_by["equal"] == "saturated"


@pytest.mark.slow
@pytest.mark.skipif(
    importlib.util.find_spec("distributed") is None,
    reason='needs the cluster extra: pip install "coop_qp[cluster]"',
)
def test_stress_through_a_local_dask_cluster(tmp_path):
    """A real local Dask cluster (2 worker processes) runs a small stress; its limits are
    those found in one process, and every run is in the store."""
    from distributed import LocalCluster

    serial = _fake_stress(tmp_path / "serial")
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        remote = _fake_stress(tmp_path / "cluster", workers=None, cluster=cluster.scheduler_address)
        real = coop_qp.stress(
            "two_panda_box",
            "object.mass",
            1.0,
            3.0,
            tmp_path / "real.jsonl",
            allocators=["alpha"],
            duration=0.05,
            grid=2,
            cluster=cluster.scheduler_address,
            progress=False,
        )
    for name, threshold in THRESHOLD.items():
        limit = remote.limits[name]
        assert limit is not None and threshold - 0.01 <= limit <= threshold
        assert serial.limits[name] is not None
    assert [r["status"] for r in sorted(real.runs, key=lambda r: r["sweep_value"])] == ["ok", "ok"]
    assert all(r["ticks"] == 50 for r in real.runs)


def test_a_tolerance_finer_than_the_values_resolve_is_refused_and_the_finest_ends(tmp_path):
    """--tol 1e-15 looped forever (points written with 12 digits collide and the store served
    them again): refused with the finest tolerance; at that finest tolerance the search ends,
    and a threshold no 12-digit value separates still ends."""
    from coop_qp.exceptions import SweepSpecError

    with pytest.raises(SweepSpecError) as info:
        _fake_stress(tmp_path, tolerance=1e-15)
    assert str(info.value) == (
        "--tol '1e-15': is finer than the 9e-09 that values written with 12 significant digits "
        "resolve over 1:10 (a billionth of the range); give at least that."
    )
    result = _fake_stress(tmp_path, tolerance=9e-9, allocators=["alpha"])
    assert result.limits["alpha"] is not None and 3.7 - 1e-8 <= result.limits["alpha"] <= 3.7
    assert len(result.runs) < 40
    THRESHOLD["narrow"] = 1.0 + 3e-13  # between two 12-digit values near 1
    try:
        tight = stress(
            "two_panda_box", "object.mass", 1.0, 1.0 + 1e-3, tmp_path / "t.jsonl",
            allocators=["alpha"], workers=1, progress=False, tolerance=1e-12,
            run_fn=_narrow_run,
        )  # fmt: skip
    finally:
        del THRESHOLD["narrow"]
    assert len(tight.runs) < 60 and tight.bound_by == {"alpha": "saturated"}


def _narrow_run(spec: RunSpec) -> dict[str, Any]:
    ok = spec.value <= THRESHOLD.get("narrow", 1.0 + 3e-13)
    return {"store_key": spec.key, "strategy": spec.strategy, "sweep_value": spec.value,
            "status": "ok" if ok else "saturated"}  # fmt: skip


# Each seeded world has its own threshold: world k holds up to BASE + STEP * (k % 5).
WORLD_THRESHOLD = {"alpha": (3.0, 0.5), "equal": (2.0, 0.25)}


def fake_world_run(spec: RunSpec) -> dict[str, Any]:
    """ok at or below the threshold of the strategy in the world of the run's seed."""
    base, step = WORLD_THRESHOLD[spec.strategy]
    assert spec.seed is not None
    ok = spec.value <= base + step * (spec.seed % 5)
    return {
        "store_key": spec.key,
        "strategy": spec.strategy,
        "sweep_value": spec.value,
        "seed": spec.seed,
        "status": "ok" if ok else "saturated",
    }


@pytest.mark.parametrize(("success", "k_needed"), [(0.6, 3), (1.0, 5), (0.2, 1)])
def test_stress_under_uncertainty_finds_the_value_held_in_p_of_the_trials(
    tmp_path, success, k_needed
):
    """With 5 trials per point on seeds 0..4 (five worlds with thresholds b + s k), the
    limit is the threshold that k_needed of the five worlds still hold, to the tolerance;
    the rate at the limit is k_needed/5 with scipy's Wilson interval, beyond it one fewer."""
    from scipy import stats

    result = stress(
        "two_panda_box",
        "object.mass",
        1.0,
        10.0,
        tmp_path / "s.jsonl",
        allocators=["alpha", "equal"],
        workers=1,
        progress=False,
        run_fn=fake_world_run,
        tolerance=0.01,
        trials=5,
        success=success,
    )
    assert result.trials == 5 and result.success == success
    for name, (base, step) in WORLD_THRESHOLD.items():
        held = sorted((base + step * k for k in range(5)), reverse=True)[k_needed - 1]
        limit = result.limits[name]
        assert limit is not None and held - 0.01 <= limit <= held
        at, beyond = result.rates[name]["limit"], result.rates[name]["beyond"]
        assert at is not None and beyond is not None
        assert (at["successes"], at["trials"], beyond["successes"]) == (k_needed, 5, k_needed - 1)
        ci = stats.binomtest(k_needed, 5).proportion_ci(method="wilson")
        assert at["success_low"] == pytest.approx(ci.low)
        assert at["success_high"] == pytest.approx(ci.high)
        assert result.bound_by[name] == "saturated"
    seeds = {(r["strategy"], r["sweep_value"], r["seed"]) for r in result.runs}
    assert len(seeds) == len(result.runs)  # each (strategy, value, seed) ran once
    assert {r["seed"] for r in result.runs} == set(range(5))
    assert "ok trials at the limit" in result.table()
    assert result.to_dict()["rates"] == result.rates


def test_success_without_trials_and_bad_fractions_are_named(tmp_path):
    """--success needs --trials; it is a fraction in (0, 1]."""
    with pytest.raises(coop_qp.CoopQPError, match="needs --trials N"):
        stress("two_panda_box", "object.mass", 1.0, 2.0, tmp_path / "s.jsonl", success=0.9)
    with pytest.raises(coop_qp.CoopQPError, match="must be a fraction above 0 and at most 1"):
        stress(
            "two_panda_box", "object.mass", 1.0, 2.0, tmp_path / "s.jsonl", trials=4, success=1.5
        )
