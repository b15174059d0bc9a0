"""``coop-qp campaign``: paired trials that share their world, statistics that an independent
recount of the store reproduces, and a killed campaign that resumes to the same result.

The campaign is real (MuJoCo closed loops of the perturbed two-Panda task, 0.2 s each) with a
torque threshold set inside the spread of the trials, so that some trials saturate and the
strategies disagree on some seeds.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy import stats

import coop_qp
from coop_qp.cli import main
from coop_qp.exceptions import OptionError
from coop_qp.status import StatusLimits
from coop_qp.studies.campaign import CampaignResult
from coop_qp.studies.store import RunStore

TASK = "perturbed_two_panda"
DURATION = 0.2  # [s]
TRIALS = 8  # 16 runs: enough that an interrupt lands mid-campaign now that runs are cheap
SEED = 11
STRATEGIES = ["alpha", "equal"]
# peak |tau|/limit of these trials spreads around 0.38-0.40: a threshold inside it
LIMITS = StatusLimits(torque_ratio_max=0.388)


def _campaign(store: Path, **kw: Any) -> CampaignResult:
    args: dict[str, Any] = {
        "seed": SEED,
        "allocators": STRATEGIES,
        "duration": DURATION,
        "limits": LIMITS,
        "workers": 1,
        "progress": False,
    }
    args.update(kw)
    return coop_qp.campaign(TASK, TRIALS, store, **args)


@pytest.fixture(scope="module")
def done(tmp_path_factory: pytest.TempPathFactory) -> tuple[CampaignResult, Path]:
    store = tmp_path_factory.mktemp("campaign") / "runs.jsonl"
    return _campaign(store), store


def _store_lines(store: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in store.read_text().splitlines()]


def _statistics(result: CampaignResult) -> dict[str, Any]:
    """What a campaign concludes (its timing columns left out: those differ between runs)."""
    return result.to_dict()


def test_paired_trials_share_their_drawn_world(done):
    """Trial k of every strategy ran with seed base + k and drew the same believed object,
    link masses, ripple phases and pushes; different trials drew different worlds."""
    result, _ = done
    assert result.seeds == [SEED + k for k in range(TRIALS)]
    by_strategy = result.records
    beliefs = []
    for k in range(TRIALS):
        first = by_strategy[STRATEGIES[0]][k]
        for name in STRATEGIES:
            rec = by_strategy[name][k]
            assert rec["seed"] == SEED + k
            assert rec["perturbations"]["seed"] == SEED + k
            assert rec["perturbations"]["drawn"] == first["perturbations"]["drawn"]
            assert rec["perturbations"]["drawn"]["pushes"]
        beliefs.append(first["perturbations"]["drawn"]["belief"]["mass"])
    assert len(set(beliefs)) == TRIALS


def test_statistics_equal_an_independent_recount_of_the_store(done):
    """Success counts, Wilson intervals (scipy), McNemar p-values (scipy's binomial test)
    and the median paired peak-torque difference recomputed from the raw store lines."""
    result, store = done
    lines = _store_lines(store)
    assert len(lines) == TRIALS * len(STRATEGIES) == len({r["store_key"] for r in lines})
    table = {(r["strategy"], r["seed"]): r for r in lines}
    ok = {
        name: [table[(name, SEED + k)]["status"] == "ok" for k in range(TRIALS)]
        for name in STRATEGIES
    }
    statuses = {r["status"] for r in lines}
    assert "ok" in statuses and len(statuses) > 1, "the threshold must split the trials"
    for summary in result.summaries:
        k = sum(ok[summary.strategy])
        ci = stats.binomtest(k, TRIALS).proportion_ci(method="wilson")
        assert (summary.successes, summary.trials) == (k, TRIALS)
        assert summary.interval.low == pytest.approx(ci.low, abs=1e-12)
        assert summary.interval.high == pytest.approx(ci.high, abs=1e-12)
        peaks = [table[(summary.strategy, SEED + j)]["peak_torque_ratio"] for j in range(TRIALS)]
        spread = summary.metrics["peak_torque_ratio"]
        assert (spread.median, spread.worst) == (np.median(peaks), max(peaks))
        assert sum(summary.status_counts.values()) == TRIALS
    (pair,) = result.pairs
    a, b = ok[pair.a], ok[pair.b]
    only_a = sum(x and not y for x, y in zip(a, b, strict=True))
    only_b = sum(y and not x for x, y in zip(a, b, strict=True))
    assert (pair.only_a, pair.only_b) == (only_a, only_b)
    n = only_a + only_b
    assert pair.p_value == pytest.approx(stats.binomtest(only_a, n).pvalue if n else 1.0)
    diff = [
        table[(pair.a, SEED + k)]["peak_torque_ratio"]
        - table[(pair.b, SEED + k)]["peak_torque_ratio"]
        for k in range(TRIALS)
    ]
    assert pair.peak_torque_ratio_difference == pytest.approx(np.median(diff), abs=1e-15)


def test_the_same_campaign_again_is_served_from_the_store(done):
    """Rerunning runs nothing and concludes the same; a longer campaign runs only the new
    trials."""
    result, store = done
    again = _campaign(store)
    assert (again.new, again.cached) == (0, TRIALS * len(STRATEGIES))
    assert _statistics(again) == _statistics(result)
    assert again.timing is not None and again.timing.runs == 0


def test_the_result_records_what_its_runs_cost(done):
    """Every new run's record says which process ran it, its time there and its closed
    loop's; the result sums them: the loops are part of the runs, the runs part of the
    worker's time, and one process (this one, workers=1) ran them all."""
    result, _ = done
    timing = result.timing
    assert timing is not None and timing.runs == TRIALS * len(STRATEGIES)
    recs = [r for rows in result.records.values() for r in rows]
    for r in recs:
        assert r["timing"]["pid"] == os.getpid()
        assert 0 < r["timing"]["loop_s"] < r["timing"]["run_s"] < timing.wall_s
    assert timing.loop_s == pytest.approx(sum(r["timing"]["loop_s"] for r in recs), rel=1e-12)
    assert (timing.workers, timing.capacity) == (1, 1)
    assert 0 < timing.simulating_fraction <= timing.in_run_fraction < 1
    assert timing.runs_per_minute == pytest.approx(60 * timing.runs / timing.wall_s)


def test_views_of_a_result(done):
    """The repr is one short line with each rate; the frame has one row per strategy; the
    HTML holds both tables; --json's dict is strict JSON."""
    result, _ = done
    text = repr(result)
    assert len(text) <= 400 and "\n" not in text and "alpha" in text and "equal" in text
    frame = result.to_frame()
    assert list(frame["strategy"]) == STRATEGIES
    assert frame["success_low"].between(0, 1).all()
    assert len(result.pairs_frame()) == 1
    assert len(result.runs_frame()) == TRIALS * len(STRATEGIES)
    page = result._repr_html_()
    assert page.count("<table>") == 2 and "McNemar" in page
    json.dumps(result.to_dict(), allow_nan=False)
    assert "McNemar" in result.table()


def test_bad_trials_are_refused_before_any_run(tmp_path, capsys):
    """--trials 0, a float and too many runs are named with their range; no store is made."""
    with pytest.raises(OptionError, match="trials: must be from 1 to 100000, got 0"):
        coop_qp.campaign(TASK, 0, tmp_path / "s.jsonl")
    with pytest.raises(OptionError, match="must be a whole number"):
        coop_qp.campaign(TASK, 2.5, tmp_path / "s.jsonl")  # type: ignore[arg-type]
    store = tmp_path / "s.jsonl"
    with pytest.raises(SystemExit) as exit_info:
        main(["campaign", TASK, "--trials", "0", "--out", str(store), "-q"])
    assert exit_info.value.code == 2
    assert "--trials: must be from 1 to 100000, got 0" in capsys.readouterr().err
    argv = ["campaign", TASK, "--trials", "2", "--out", str(store), "--html", str(store)]
    assert main(argv) == 2
    assert "is the same file as --out" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["campaign", TASK, "--trials", "2", "--workers", "1", "--cluster", "tcp://x:1"])
    assert "not allowed with argument" in capsys.readouterr().err
    assert not store.exists()


@pytest.mark.slow
def test_a_killed_campaign_resumes_to_the_same_result(done, tmp_path):
    """SIGINT after some runs exits 130 with the resume hint; the same campaign then runs
    only the missing trials, writes each key once and concludes as an uninterrupted one."""
    result, _ = done
    store = tmp_path / "runs.jsonl"
    command = [
        sys.executable,
        "-m",
        "coop_qp.cli",
        "campaign",
        TASK,
        "--trials",
        str(TRIALS),
        "--seed",
        str(SEED),
        "--allocators",
        ",".join(STRATEGIES),
        "--duration",
        str(DURATION),
        "--max-torque-ratio",
        str(LIMITS.torque_ratio_max),
        "--workers",
        "1",
        "--out",
        str(store),
        "-q",
    ]
    env = {**os.environ, "PYTHONPATH": str(Path(coop_qp.__file__).parents[1])}
    proc = subprocess.Popen(command, stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + 240.0
    while time.monotonic() < deadline and proc.poll() is None:
        if store.exists() and len(store.read_bytes().splitlines()) >= 2:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the campaign ended before it could be interrupted"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "To resume, run the same command" in err
    before = len(RunStore(store).records())  # a line torn by the signal does not count
    assert 2 <= before < TRIALS * len(STRATEGIES)
    resumed = _campaign(store)
    assert resumed.new == TRIALS * len(STRATEGIES) - before
    lines = _store_lines(store)
    assert len(lines) == len({r["store_key"] for r in lines}) == TRIALS * len(STRATEGIES)
    assert _statistics(resumed) == _statistics(result)


def test_command_line_writes_json_and_figures_from_the_store(done, tmp_path, capsys):
    """``coop-qp campaign`` on a finished store runs nothing, prints the table to stderr
    when the JSON goes to stdout, writes the same statistics as the API and three figures."""
    result, store = done
    argv = ["campaign", TASK, "--trials", str(TRIALS), "--seed", str(SEED)]
    argv += ["--allocators", ",".join(STRATEGIES), "--duration", str(DURATION)]
    argv += ["--max-torque-ratio", str(LIMITS.torque_ratio_max), "--workers", "1"]
    argv += ["--out", str(store), "--json", "-", "--plot", str(tmp_path / "plots"), "-q"]
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out) == json.loads(json.dumps(result.to_dict()))
    assert f"0 runs done, {TRIALS * len(STRATEGIES)} already in" in captured.err
    assert "McNemar" in captured.err
    names = sorted(p.name for p in (tmp_path / "plots").iterdir())
    assert names == [f"{TASK}_campaign_{n}.png" for n in ("ecdf", "success", "wins")]


@pytest.mark.slow
def test_a_campaign_in_a_pool_concludes_as_in_one_process(done, tmp_path):
    """Two worker processes, a fresh store: the same records' statistics as the runs made
    in this process (a run is reproduced from its seed in another process), and the runs
    shared by two long-lived workers (no process per run)."""
    result, _ = done
    pooled = _campaign(tmp_path / "pool.jsonl", workers=2)
    assert pooled.new == TRIALS * len(STRATEGIES)
    assert _statistics(pooled) == _statistics(result)
    # The workers are kept between runs: 16 runs, at most 2 processes, none of them this one.
    pids = {r["timing"]["pid"] for rows in pooled.records.values() for r in rows}
    assert 1 <= len(pids) <= 2 < pooled.new and os.getpid() not in pids
    assert pooled.timing is not None and pooled.timing.workers == len(pids)


def test_set_overrides_are_checked_and_change_the_keys(done, tmp_path, capsys):
    """--set names a field that is not in the task before any run; a real override (one
    more tick of latency) is another world, so its trials are new keys, not the stored ones."""
    argv = ["campaign", TASK, "--trials", "2", "--out", str(tmp_path / "s.jsonl"), "-q"]
    assert main([*argv, "--set", "object.nonsense=1"]) == 2
    assert "object.nonsense" in capsys.readouterr().err
    assert not (tmp_path / "s.jsonl").exists()
    result, _ = done
    other = [
        s.key
        for specs in _campaign(
            tmp_path / "o.jsonl", overrides={"perturbations.latency_ticks": 2}, run_fn=_no_run
        ).specs.values()
        for s in specs
    ]
    stored = {s.key for specs in result.specs.values() for s in specs}
    assert stored.isdisjoint(other) and len(other) == len(stored)


def _no_run(spec: Any) -> dict[str, Any]:
    """A stand-in for a run (the test looks at the keys only)."""
    return {"store_key": spec.key, "strategy": spec.strategy, "seed": spec.seed, "status": "ok"}


def test_the_table_names_the_strategies_that_ran_the_reference_code(tmp_path):
    """A campaign whose strategy ran no compiled path ends its table with the reason; one
    whose every run was compiled has no such line."""
    from coop_qp.kernels import JIT

    result = coop_qp.campaign(
        "two_panda_pads", 1, tmp_path / "runs.jsonl", controllers=["qp", "qp_minimax"],
        duration=0.02, progress=False,
    )  # fmt: skip
    lines = result.table().splitlines()
    assert lines[-1].startswith("ticks by the readable reference code, not compiled: ")
    assert ("qp_minimax: friction grasps" in lines[-1]) is JIT
    assert ("qp," in lines[-1].split(": ", 1)[1]) is not JIT


def test_the_campaign_summary_counts_the_runs_status_not_the_runners(tmp_path, capsys):
    """Two trials that saturate (a tight --max-torque-ratio; each runner ends 'ok'): the
    summary line of the strategy says 0/2 ok and 'saturated 2'; one strategy has no pair to
    compare, and no pair table."""
    argv = ["campaign", TASK, "--trials", "2", "--allocators", "alpha", "--duration", "0.02"]
    argv += ["--max-torque-ratio", "0.2", "--workers", "1"]
    assert main([*argv, "--out", str(tmp_path / "runs.jsonl"), "-q"]) == 0
    out = capsys.readouterr().out
    (line,) = [x for x in out.splitlines() if x.startswith("alpha ")]
    assert line.split()[1:7] == ["0/2", "0", "%", "[0,", "66]", "saturated"]
    assert line.split()[7] == "2"
    assert "McNemar" not in out  # one strategy: no pair table


def test_the_recount_script_agrees_with_a_campaign_and_catches_a_wrong_figure(done, tmp_path):
    """benchmarks/recount_campaign.py (numpy and scipy alone) recounts the campaign's --json
    from its store and exits 0; one discordant count changed in the JSON makes it exit 1,
    naming the pair and the figure."""
    result, store = done
    script = Path(__file__).parents[2] / "benchmarks" / "recount_campaign.py"
    good = tmp_path / "campaign.json"
    good.write_text(json.dumps(result.to_dict()))
    ran = subprocess.run(
        [sys.executable, str(script), str(store), str(good)], capture_output=True, text=True
    )
    assert ran.returncode == 0, ran.stdout + ran.stderr
    assert "the trials of each seed drew the same world" in ran.stdout
    wrong = result.to_dict()
    wrong["pairs"][0]["only_a_ok"] += 1
    bad = tmp_path / "wrong.json"
    bad.write_text(json.dumps(wrong))
    ran = subprocess.run(
        [sys.executable, str(script), str(store), str(bad)], capture_output=True, text=True
    )
    assert ran.returncode == 1
    assert f"{wrong['pairs'][0]['a']} vs {wrong['pairs'][0]['b']}: only_a_ok is" in ran.stdout
