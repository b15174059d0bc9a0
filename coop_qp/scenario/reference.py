"""The task-file reference, generated: every field of a task file with its type, unit and
meaning, the ``[limits]`` thresholds and every registered controller's parameters.

The ``[limits]`` and ``[controller]`` tables are read from their parameter dataclasses
(:class:`~coop_qp.status.StatusLimits`, each controller's params: the same
:func:`~coop_qp.params.describe` rows as ``coop-qp --help``), so they cannot drift from the
code; the other tables are listed in :data:`TASK_FIELDS`, which a test checks key by key
against the fields the reader accepts. ``docs/tasks.md`` holds the output between two
markers; the documentation build regenerates it and a test checks that the committed copy is
current (``python -m coop_qp.scenario.reference docs/tasks.md`` rewrites it).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

BEGIN = "<!-- begin generated: task-file reference (python -m coop_qp.scenario.reference) -->"
END = "<!-- end generated: task-file reference -->"


@dataclass(frozen=True)
class FieldDoc:
    """One field of a task file's table.

    Attributes:
        table: ``""`` (top level), ``object``, ``robots``, ``robots.grasp``, ``trajectory``,
            ``trajectory.sines``, ``controller``, ``belief``.
        key: the field's name in that table.
        kind: its type as the reader checks it.
        unit: SI unit ("" when none).
        meaning: what it is, with its default.
    """

    table: str
    key: str
    kind: str
    unit: str
    meaning: str


TASK_FIELDS: tuple[FieldDoc, ...] = (
    FieldDoc("", "name", "string", "", "defaults to the file name"),
    FieldDoc("", "description", "string", "", "one line"),
    FieldDoc("", "duration", "number > 0", "s", "simulated time"),
    FieldDoc("", "dt", "number > 0", "s", "control period = MuJoCo step (default 0.001)"),
    FieldDoc("object", "mass", "number > 0", "kg", "true mass (what MuJoCo simulates)"),
    FieldDoc(
        "object", "size", "3 numbers > 0", "m", "box edge lengths along the object frame axes"
    ),
    FieldDoc("object", "com", "3 numbers", "m", "centre of mass in the object frame (default 0)"),
    FieldDoc(
        "object",
        "inertia",
        "3 numbers or 3x3",
        "kg m^2",
        "about the centre of mass, object axes (default: solid box); must be positive definite "
        "and satisfy the triangle inequality",
    ),
    FieldDoc("object", "pose", "`{xyz, rpy}`", "m, rad", "initial placement of the object frame"),
    FieldDoc("robots", "name", "string", "", "unique arm name (default `<model>_<k>`)"),
    FieldDoc("robots", "model", "string", "", "a robot definition in `robots/` (`coop-qp robots`)"),
    FieldDoc("robots", "base", "`{xyz, rpy}`", "m, rad", "base placement in the world"),
    FieldDoc(
        "robots", "grasp", "`{xyz, rpy}`", "m, rad", "hand (end-effector) frame in the object frame"
    ),
    FieldDoc(
        "robots",
        "q0",
        "n numbers",
        "rad",
        "initial joints; default: inverse kinematics of the grasp seeded with the home posture "
        "(an unreachable grasp is an error that says by how much it misses)",
    ),
    FieldDoc(
        "robots.grasp",
        "type",
        '`"weld"` or `"contact"`',
        "",
        "`weld` (default): a rigid grasp; `contact`: a flat friction pad fixed to the hand, "
        "pressed on the face of the box the hand frame sits on (origin on the face, z axis into "
        "the box: checked)",
    ),
    FieldDoc(
        "robots.grasp",
        "size",
        "2 numbers",
        "m",
        "contact: pad edges along the hand's x and y axes; default `[0.06, 0.06]`",
    ),
    FieldDoc(
        "robots.grasp",
        "friction",
        "number > 0",
        "-",
        "contact: Coulomb coefficient of pad on box; default 0.8 (rubber); the numeric field "
        "`coop-qp stress` varies",
    ),
    FieldDoc(
        "robots.grasp",
        "torsional",
        "number >= 0",
        "m",
        "contact: MuJoCo torsional friction of each contact point (`condim` 4); default 0 (the "
        "controllers ignore it)",
    ),
    FieldDoc(
        "robots.grasp",
        "thickness",
        "number > 0",
        "m",
        "contact: pad thickness (geometry); default 0.01",
    ),
    FieldDoc(
        "trajectory",
        "type",
        "`min_jerk`, `hold`, `sines`",
        "",
        "desired motion of the object frame (default `hold`)",
    ),
    FieldDoc(
        "trajectory",
        "displacement",
        "`{xyz, rpy}`",
        "m, rad",
        "`min_jerk`: translation (world axes) and rotation `Exp(log(R(rpy)))` applied in world "
        "axes",
    ),
    FieldDoc(
        "trajectory", "start", "number >= 0", "s", "`min_jerk`: when the move starts (default 0)"
    ),
    FieldDoc(
        "trajectory",
        "time",
        "number > 0",
        "s",
        "`min_jerk`: how long the move takes (default 1); it holds before and after",
    ),
    FieldDoc(
        "trajectory",
        "sines",
        "`[[trajectory.sines]]` entries",
        "",
        "`sines`: one term each (the fields below)",
    ),
    FieldDoc("trajectory", "ramp", "number >= 0", "s", "`sines`: minimum-jerk fade-in (default 1)"),
    FieldDoc(
        "trajectory.sines",
        "axis",
        "`x y z rx ry rz`",
        "",
        "translation (`x y z`) or rotation vector (`rx ry rz`) component",
    ),
    FieldDoc("trajectory.sines", "amplitude", "number", "m or rad", "amplitude of the term"),
    FieldDoc("trajectory.sines", "frequency", "number > 0", "Hz", "frequency of the term"),
    FieldDoc(
        "controller",
        "type",
        "string",
        "",
        "a registered controller (below; `coop-qp run --help`); default `augmented_object`",
    ),
    FieldDoc(
        "controller",
        "allocator",
        "string",
        "",
        "for a controller that shares `F_o`: `alpha` (default), `equal`, `non_squeezing`, ... "
        "(below)",
    ),
    FieldDoc("belief", "mass", "number > 0", "kg", "believed mass (default: the truth)"),
    FieldDoc("belief", "com", "3 numbers", "m", "believed centre of mass (default: the truth)"),
    FieldDoc(
        "belief",
        "inertia",
        "3 numbers or 3x3",
        "kg m^2",
        "believed inertia; without it, the true inertia scaled by the mass ratio",
    ),
)
"""The fields of the tables the task-file reader parses by hand (the others come from
parameter dataclasses)."""


def _heading(table: str) -> str:
    if not table:
        return "top level"
    if table in ("robots", "trajectory.sines"):
        return f"`[[{table}]]`"
    if table == "robots.grasp":
        return "`[[robots]]` `grasp`"
    return f"`[{table}]`"


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


PUSH_FIELDS: tuple[FieldDoc, ...] = (
    FieldDoc(
        "perturbations.pushes",
        "at_s",
        "number >= 0",
        "s",
        "when a push on the object starts, on the task's clock",
    ),
    FieldDoc(
        "perturbations.pushes", "duration_s", "number > 0", "s", "how long it lasts (whole steps)"
    ),
    FieldDoc("perturbations.pushes", "force_N", "3 numbers", "N", "force, world axes (default 0)"),
    FieldDoc(
        "perturbations.pushes",
        "torque_Nm",
        "3 numbers",
        "N m",
        "pure torque, world axes (default 0)",
    ),
    FieldDoc(
        "perturbations.pushes",
        "point",
        "3 numbers",
        "m",
        "where the force acts, object frame, on or inside the box (default the origin)",
    ),
)
"""The fields of one ``[[perturbations.pushes]]`` entry (:class:`PushSpec`)."""


def _params_table(cls: type, skip: tuple[str, ...] = ()) -> list[str]:
    from coop_qp.params import describe

    lines = ["| key | default | unit | meaning |", "|---|---|---|---|"]
    for name, default, unit, text in describe(cls):
        if name in skip:
            continue
        lines.append(f"| `{name}` | `{default}` | {_cell(unit)} | {_cell(text)} |")
    return lines


def markdown() -> str:
    """The reference as Markdown (the block between :data:`BEGIN` and :data:`END`)."""
    from coop_qp.allocators.registry import allocator_registry
    from coop_qp.controllers.registry import controller_registry
    from coop_qp.scenario.perturbations import Perturbations
    from coop_qp.status import StatusLimits

    lines = [BEGIN, "", "| table | field | type | unit | meaning |", "|---|---|---|---|---|"]
    for f in TASK_FIELDS:
        lines.append(
            f"| {_heading(f.table)} | `{f.key}` | {_cell(f.kind)} | {_cell(f.unit)} | "
            f"{_cell(f.meaning)} |"
        )
    lines += ["", "### `[limits]`", "", *_params_table(StatusLimits)]
    lines += [
        "",
        "### `[perturbations]`",
        "",
        "Every entry is optional; an absent or all-zero table is the ideal run, bit for bit "
        "([perturbations.md](perturbations.md)).",
        "",
        *_params_table(Perturbations, skip=("pushes",)),
        "",
        "`[[perturbations.pushes]]`, one table per push:",
        "",
        "| field | type | unit | meaning |",
        "|---|---|---|---|",
    ]
    for f in PUSH_FIELDS:
        lines.append(f"| `{f.key}` | {_cell(f.kind)} | {_cell(f.unit)} | {_cell(f.meaning)} |")
    lines += ["", "### Allocators (`[controller]` `allocator`)", ""]
    lines += ["| name | what |", "|---|---|"]
    for name, alloc in allocator_registry().items():
        lines.append(f"| `{name}` | {_cell(alloc.summary)} |")
    for name, entry in controller_registry().items():
        uses = " It shares the load through the allocator." if entry.uses_allocator else ""
        arms = f" At most {entry.max_arms} arms." if entry.max_arms is not None else ""
        lines += [
            "",
            f'### `[controller]` `type = "{name}"`',
            "",
            f"{entry.summary}.{uses}{arms} Parameters (`{entry.params.__name__}`):",
            "",
            *_params_table(entry.params),
        ]
    lines += ["", END]
    return "\n".join(lines)


def replace_block(text: str, block: str) -> str:
    """``text`` with the part from :data:`BEGIN` to :data:`END` replaced by ``block``.

    Raises:
        ValueError: the markers are missing or out of order.
    """
    start, stop = text.find(BEGIN), text.find(END)
    if start < 0 or stop < start:
        raise ValueError(f"the page lacks the markers {BEGIN!r} ... {END!r}")
    return text[:start] + block + text[stop + len(END) :]


def main(argv: list[str]) -> int:
    """Rewrite the generated block of each page named in ``argv``."""
    from coop_qp.outputs import atomic_write_text

    for name in argv:
        path = Path(name)
        atomic_write_text(path, replace_block(path.read_text(encoding="utf-8"), markdown()))
        print(f"{path}: task-file reference regenerated")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
