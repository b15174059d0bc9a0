"""What a campaign of short runs costs: runs per minute with 1 and 2 workers and through a
local Dask cluster, and the fraction of the workers' time spent simulating.

    python benchmarks/bench_campaign.py [--task perturbed_two_panda] [--trials 200]
        [--allocators alpha,equal] [--duration 0.2] [--configs 1,2,dask2] [--json PATH]

Each configuration runs the same campaign (``trials`` x strategies runs, paired seeds) into
a fresh store, in a fresh Python process started by this script, so that each pays what a
command pays: its imports, its workers' start and their loading of the compiled kernels
(compiled once beforehand: run ``coop-qp run`` first on a new machine). ``1``: the runs in
that process; ``2``: two worker processes (``--workers 2``); ``dask2``: a
``distributed.LocalCluster`` of 2 worker processes with 1 thread each, through
``--cluster`` (its start is outside the timed campaign, and reported). The figures are
:class:`~coop_qp.studies.campaign.CampaignTiming`'s: runs per minute of wall time, the
closed loops' share of the workers' time (capacity x wall) and of the runs' own time.

Not a test: numbers depend on the machine and its load (printed with them).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ONE = """
import json, sys, time
import coop_qp
from coop_qp.status import StatusLimits
task, trials, allocators, duration, store, workers, cluster = json.loads(sys.argv[1])
started = time.perf_counter()
r = coop_qp.campaign(task, trials, store, seed=0, allocators=allocators, duration=duration,
                     workers=workers, cluster=cluster, progress=False)
out = r.timing.to_dict()
out["command_s"] = time.perf_counter() - started
out["statuses"] = {s.strategy: s.status_counts for s in r.summaries}
print(json.dumps(out))
"""


def run_config(args: argparse.Namespace, config: str, folder: Path) -> dict[str, Any]:
    store = str(folder / f"{config}.jsonl")
    cluster = None
    workers = 1
    extra: dict[str, Any] = {}
    local = None
    if config.startswith("dask"):
        from distributed import LocalCluster

        t0 = time.perf_counter()
        n = int(config.removeprefix("dask"))
        local = LocalCluster(n_workers=n, threads_per_worker=1, processes=True)
        cluster = local.scheduler_address
        extra["cluster_start_s"] = time.perf_counter() - t0
    else:
        workers = int(config)
    try:
        load0 = os.getloadavg()
        payload = json.dumps(
            [args.task, args.trials, args.allocators.split(","), args.duration, store, workers,
             cluster]
        )  # fmt: skip
        proc = subprocess.run(
            [sys.executable, "-c", ONE, payload], capture_output=True, text=True, check=True
        )
        out = json.loads(proc.stdout.strip().splitlines()[-1])
    finally:
        if local is not None:
            local.close()
    out.update(extra, config=config, load_before=load0, load_after=os.getloadavg())
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--task", default="perturbed_two_panda")
    p.add_argument("--trials", type=int, default=200)
    p.add_argument("--allocators", default="alpha,equal")
    p.add_argument("--duration", type=float, default=0.2, help="[s] per run")
    p.add_argument("--configs", default="1,2,dask2")
    p.add_argument("--json", default=None)
    a = p.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for config in a.configs.split(","):
            row = run_config(a, config, Path(tmp))
            rows.append(row)
            print(
                f"{config:>6}: {row['runs']} runs in {row['wall_s']:.1f} s "
                f"({row['command_s']:.1f} s with the start), {row['runs_per_minute']:.0f} "
                f"runs/min, simulating {100 * row['simulating_fraction']:.0f} % of the "
                f"workers' time ({100 * row['in_run_fraction']:.0f} % of the runs' own), "
                f"{row['workers']} worker process(es), load {row['load_before'][0]:.2f} -> "
                f"{row['load_after'][0]:.2f}"
                + (
                    f", cluster start {row['cluster_start_s']:.1f} s"
                    if "cluster_start_s" in row
                    else ""
                ),  # fmt: skip
                flush=True,
            )
    base = next((r for r in rows if r["config"] == "1"), None)
    if base is not None:
        for r in rows:
            if r is not base:
                print(f"{r['config']} / 1: {r['runs_per_minute'] / base['runs_per_minute']:.2f}x")
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
