"""Stress sweeps: one task, one field varied over values, several controllers or allocators.

Each finished run is appended to a JSON-lines file at once (one line per run, flushed), so
a crash or Ctrl-C loses nothing already computed; running the same sweep again with the
same output file skips the runs it holds (resume).
"""

from __future__ import annotations

import copy
import json
import tomllib
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from coop_qp.exceptions import ScenarioError
from coop_qp.metrics import json_default
from coop_qp.scenario.task_file import Scenario, find_task, parse_scenario


@dataclass(frozen=True)
class SweepPoint:
    """One run of a sweep."""

    value: float
    controller: str | None
    allocator: str | None

    @property
    def key(self) -> str:
        return json.dumps([self.value, self.controller, self.allocator])


def override(data: dict[str, Any], field: str, value: Any, path: Path) -> dict[str, Any]:
    """A copy of a parsed task with ``field`` (dotted, e.g. ``object.mass`` or
    ``robots.0.base.xyz.2``) set to ``value``."""
    out = copy.deepcopy(data)
    node: Any = out
    parts = field.split(".")
    for k, part in enumerate(parts[:-1]):
        key: Any = int(part) if isinstance(node, list) else part
        try:
            node = node[key]
        except (KeyError, IndexError, TypeError) as exc:
            raise ScenarioError(
                path, ".".join(parts[: k + 1]), "no such field to sweep in this task."
            ) from exc
    last: Any = int(parts[-1]) if isinstance(node, list) else parts[-1]
    if isinstance(node, dict) and last not in node and not isinstance(value, int | float):
        raise ScenarioError(path, field, "no such field to sweep in this task.")
    node[last] = value
    return out


def scenarios(
    task: str | Path, field: str, values: Sequence[float]
) -> Iterator[tuple[float, Scenario]]:
    """The task with ``field`` set to each value, validated."""
    path = find_task(task)
    data = tomllib.loads(path.read_text())
    for value in values:
        yield value, parse_scenario(override(data, field, float(value), path), path)


def done_keys(out: Path) -> set[str]:
    """Keys of the runs already in a sweep's output file."""
    if not out.is_file():
        return set()
    keys = set()
    for line in out.read_text().splitlines():
        if line.strip():
            try:
                keys.add(json.loads(line)["sweep_key"])
            except (json.JSONDecodeError, KeyError):
                continue  # a line cut by a crash: that run is redone
    return keys


def run_sweep(
    task: str | Path,
    field: str,
    values: Sequence[float],
    out: Path,
    controllers: Sequence[str | None] = (None,),
    allocators: Sequence[str | None] = (None,),
    runner: Callable[..., Any] | None = None,
    progress: bool = True,
) -> tuple[int, int]:
    """Run the sweep, appending to ``out``; returns (runs done now, runs skipped as done)."""
    from coop_qp.api import run

    runner = runner or run
    points = [SweepPoint(float(v), c, a) for v in values for c in controllers for a in allocators]
    done = done_keys(out)
    todo = [p for p in points if p.key not in done]
    by_value = dict(scenarios(task, field, sorted({p.value for p in todo})))
    out.parent.mkdir(parents=True, exist_ok=True)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(
            total=len(points), initial=len(points) - len(todo), unit="run", desc=f"sweep {field}"
        )
    count = 0
    try:
        with out.open("a") as f:
            for p in todo:
                result = runner(by_value[p.value], controller=p.controller, allocator=p.allocator)
                row = {
                    "sweep_key": p.key,
                    "sweep_field": field,
                    "sweep_value": p.value,
                    **result.metrics.to_dict(),
                }
                f.write(json.dumps(row, default=json_default) + "\n")
                f.flush()
                count += 1
                if bar is not None:
                    bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return count, len(points) - len(todo)


def read_sweep(out: Path) -> list[dict[str, Any]]:
    """Every complete row of a sweep's output file."""
    rows = []
    for line in out.read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return rows
