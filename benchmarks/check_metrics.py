"""Record the metrics of every shipped task, or compare them with a recorded file.

    python benchmarks/check_metrics.py --record before.json
    python benchmarks/check_metrics.py --compare before.json

Every task of ``tasks/`` runs for ``--duration`` seconds with its own controller and with
``augmented_object`` (alpha), ``qp`` and ``qp_minimax``; what is kept is the text the CLI
prints (:func:`coop_qp.metrics.format_summary`) without the lines that are timings, so
"unchanged to the printed digit" is a string comparison. Not a test: it takes minutes.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from coop_qp.api import run
from coop_qp.metrics import format_summary

TASKS = Path(__file__).resolve().parents[1] / "tasks"
TIMING_WORDS = ("tick median", "time_us", "tick_time", "solve_time", "budget_exceeded")


def printed(task: str, controller: str | None, allocator: str | None, duration: float) -> str:
    """The printed summary of one run, timing lines removed."""
    m = run(task, controller=controller, allocator=allocator, duration=duration).metrics
    lines = format_summary(m).splitlines()
    return "\n".join(line for line in lines if not any(w in line for w in TIMING_WORDS))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--record", type=Path)
    parser.add_argument("--compare", type=Path)
    parser.add_argument("--duration", type=float, default=2.0)
    parser.add_argument("--tasks", default="")
    args = parser.parse_args()
    tasks = args.tasks.split(",") if args.tasks else sorted(p.stem for p in TASKS.glob("*.toml"))
    combos = [(None, None), ("augmented_object", "alpha"), ("qp", None), ("qp_minimax", None)]
    out: dict[str, str] = {}
    for task in tasks:
        for controller, allocator in combos:
            key = f"{task}:{controller or 'default'}:{allocator or ''}"
            out[key] = printed(task, controller, allocator, args.duration)
            print(key, flush=True)
    if args.record:
        args.record.write_text(json.dumps(out, indent=1))
    if args.compare:
        before = json.loads(args.compare.read_text())
        bad = [k for k in out if before.get(k) != out[k]]
        for k in bad:
            print(f"--- {k} differs\nbefore:\n{before.get(k)}\nnow:\n{out[k]}")
        print(f"{len(out) - len(bad)} of {len(out)} runs print the same metrics")
        return 1 if bad else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
