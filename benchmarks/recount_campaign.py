"""Recount a campaign from its store, independently of coop_qp, and compare with its --json.

    python benchmarks/recount_campaign.py RUNS.jsonl CAMPAIGN.json

Reads the store's records (one JSON object a line) and the statistics that
``coop-qp campaign ... --json CAMPAIGN.json`` wrote, recounts every figure from the records
with numpy and scipy alone (no coop_qp import: the check shares no code with what it checks)
and prints each disagreement. It checks, per strategy: the trials, the successes and each
status count, the Wilson 95 % interval (``scipy.stats.binomtest(...).proportion_ci``),
median / p90 / worst of every reported metric; per pair: the concordant and discordant trials,
the exact McNemar p-value (``scipy.stats.binomtest`` at 1/2) and the median paired difference
of the peak torque ratio; and that the trials of one seed share their world (the same drawn
belief, link masses and pushes in every strategy's record). Exit 0 when everything agrees,
1 otherwise.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

STATUSES = (
    "ok",
    "saturated",
    "tracking_lost",
    "diverged",
    "grasp_lost",
    "controller_failed",
    "bound_exceeded",
    "invalid",
)
METRICS = (
    "peak_torque_ratio",
    "position_error_max_m",
    "orientation_error_max_rad",
    "internal_force_rms_N",
    "slip_max_m",
)
REL_TOL = 1e-9


def _close(a: Any, b: Any) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return math.isclose(float(a), float(b), rel_tol=REL_TOL, abs_tol=1e-15)


def _finite(records: list[dict[str, Any]], key: str) -> np.ndarray:
    values = [r.get(key) for r in records]
    return np.array([v for v in values if isinstance(v, int | float) and math.isfinite(v)])


def recount(store: Path, summary: dict[str, Any]) -> list[str]:
    """Every disagreement between the store's records and the campaign's statistics."""
    seeds = list(range(summary["base_seed"], summary["base_seed"] + summary["trials"]))
    names = [s["strategy"] for s in summary["strategies"]]
    by: dict[tuple[str, int], dict[str, Any]] = {}
    problems: list[str] = []
    for line in store.read_text(encoding="utf-8").splitlines():
        r = json.loads(line)
        if r.get("task") != summary["task"] and r.get("status") != "invalid":
            continue
        key = (r.get("strategy"), r.get("seed"))
        if key[0] in names and key[1] in seeds:
            if key in by:
                problems.append(f"{key}: two records in the store (give a store of one campaign)")
            by[key] = r
    runs: dict[str, list[dict[str, Any]]] = {}
    for name in names:
        missing = [k for k in seeds if (name, k) not in by]
        if missing:
            problems.append(f"{name}: no record for seeds {missing[:5]}")
        runs[name] = [by[(name, k)] for k in seeds if (name, k) in by]

    for s in summary["strategies"]:
        rs = runs[s["strategy"]]
        n = len(rs)
        ok = sum(r["status"] == "ok" for r in rs)
        ci = stats.binomtest(ok, n).proportion_ci(confidence_level=0.95, method="wilson")
        expected: dict[str, Any] = {
            "trials": n,
            "successes": ok,
            "success_rate": ok / n,
            "success_low": ci.low,
            "success_high": ci.high,
        }
        for st in STATUSES:
            expected[f"n_{st}"] = sum(r["status"] == st for r in rs)
        for m in METRICS:
            values = _finite(rs, m)
            if values.size:
                expected[f"{m}_median"] = float(np.median(values))
                expected[f"{m}_p90"] = float(np.percentile(values, 90))
                expected[f"{m}_worst"] = float(np.max(values))
        for key, value in expected.items():
            if not _close(s.get(key), value):
                problems.append(f"{s['strategy']}: {key} is {s.get(key)}, recounted {value}")

    for p in summary["pairs"]:
        a = {r["seed"]: r for r in runs[p["a"]]}
        b = {r["seed"]: r for r in runs[p["b"]]}
        common = [k for k in seeds if k in a and k in b]
        only_a = sum(a[k]["status"] == "ok" and b[k]["status"] != "ok" for k in common)
        only_b = sum(a[k]["status"] != "ok" and b[k]["status"] == "ok" for k in common)
        both = sum(a[k]["status"] == "ok" and b[k]["status"] == "ok" for k in common)
        pval = 1.0 if only_a + only_b == 0 else stats.binomtest(only_a, only_a + only_b).pvalue
        diffs = [
            a[k]["peak_torque_ratio"] - b[k]["peak_torque_ratio"]
            for k in common
            if all(
                isinstance(x.get("peak_torque_ratio"), int | float)
                and math.isfinite(x["peak_torque_ratio"])
                for x in (a[k], b[k])
            )
        ]
        expected = {
            "only_a_ok": only_a,
            "only_b_ok": only_b,
            "both_ok": both,
            "neither_ok": len(common) - only_a - only_b - both,
            "mcnemar_p": pval,
            "peak_torque_ratio_median_difference": float(np.median(diffs)) if diffs else None,
            "paired_trials": len(diffs),
        }
        for key, value in expected.items():
            if not _close(p.get(key), value):
                problems.append(f"{p['a']} vs {p['b']}: {key} is {p.get(key)}, recounted {value}")

    for k in seeds:
        worlds = {}
        for name in names:
            r = by.get((name, k))
            if r is None or r["status"] == "invalid":
                continue
            drawn = r.get("perturbations", {}).get("drawn", {})
            world = {key: drawn.get(key) for key in ("belief", "link_mass_factors", "pushes")}
            worlds[name] = json.dumps(world, sort_keys=True)
        if len(set(worlds.values())) > 1:
            problems.append(f"seed {k}: the strategies' records drew different worlds")
    return problems


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    store, stats_file = Path(argv[0]), Path(argv[1])
    summary = json.loads(stats_file.read_text(encoding="utf-8"))
    problems = recount(store, summary)
    n = sum(s["trials"] for s in summary["strategies"])
    if problems:
        print("\n".join(problems))
        print(f"{len(problems)} disagreements over {n} runs")
        return 1
    print(
        f"{summary['task']}: {len(summary['strategies'])} strategies x {summary['trials']} "
        f"trials ({n} runs), {len(summary['pairs'])} pairs: every figure of {stats_file} "
        f"recounted from {store}; the trials of each seed drew the same world"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
