"""Task (scenario) files: what the team must do, as a TOML file validated into typed data.

A task names the object, the arms (model, base, grasp), the desired motion, the
controller and, optionally, what the controller believes about the object. Every error
names the file, the field, the bad value and what is allowed; unknown fields are errors.
See ``docs/tasks.md`` for every field with its unit.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from coop_qp.allocators.registry import allocator_entry
from coop_qp.arguments import path_arg
from coop_qp.arms.catalog import known_robots
from coop_qp.bounds import MAX_TICKS, read_toml
from coop_qp.controllers.registry import controller_entry
from coop_qp.exceptions import ScenarioError, UnknownNameError
from coop_qp.models.contact import DEFAULT_PAD_FRICTION, DEFAULT_PAD_SIZE, ContactPad
from coop_qp.models.rigid_object import InertialParameters, RigidObject, box_inertia
from coop_qp.params import convert, from_table, unknown_keys
from coop_qp.scenario.perturbations import Perturbations, parse_perturbations
from coop_qp.spatial import se3
from coop_qp.status import StatusLimits

DEFAULT_TASK = "two_panda_box"
MAX_DISTANCE = 100.0  # [m] bound on every position in a task (a typo, not a workspace)


def tick_count(duration: float, dt: float) -> int:
    """Control ticks of a run of ``duration`` [s] at step ``dt`` [s].

    Raises:
        ValueError: not finite and positive, shorter than one step, or over
            :data:`MAX_TICKS` ticks; the message says which and the fix (callers re-raise it
            naming the task field or the option).
    """
    for label, value in (("duration", duration), ("dt", dt)):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"the {label} must be a number [s], got {value!r}.")
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"the {label} must be positive and finite [s], got {value!r}.")
    ticks = int(round(duration / dt))
    if ticks < 1:
        raise ValueError(
            f"a duration of {duration!r} s is shorter than one step of {dt!r} s; give at least "
            f"{dt!r} s."
        )
    if ticks > MAX_TICKS:
        raise ValueError(
            f"{duration!r} s at a step of {dt!r} s is {ticks:,} ticks; at most {MAX_TICKS:,} "
            f"fit in the run log (about 1 GB). Shorten the duration or lengthen the step."
        )
    return ticks


def task_search_path() -> list[Path]:
    """Folders where a task given by name (not path) is looked up, first match wins.

    The user's folders first (``COOP_QP_TASK_PATH``, ``os.pathsep``-separated), then the
    source checkout's ``tasks/`` (editable install), then the copy packaged in the wheel. A
    name is looked up in the current folder before all of them (:func:`find_task`).
    """
    from coop_qp.arms.catalog import env_folders, package_data_folder, source_checkout_folder

    paths = env_folders("COOP_QP_TASK_PATH")
    for candidate in (source_checkout_folder("tasks"), package_data_folder("tasks")):
        if candidate is not None:
            paths.append(candidate)
    return paths


def known_tasks() -> list[str]:
    """The names of the tasks in :func:`task_search_path`."""
    return sorted({f.stem for d in task_search_path() if d.is_dir() for f in d.glob("*.toml")})


def shipped_task(name: str | Path) -> Path | None:
    """The shipped task file of that name (``two_panda_box``), or None: :func:`find_task`
    prefers a file of the same name in the current folder, and the CLI says so."""
    text = str(name)
    if not text or "/" in text or text.endswith(".toml"):
        return None
    for folder in task_search_path():
        candidate = folder / f"{text}.toml"
        if candidate.is_file():
            return candidate
    return None


def find_task(name_or_path: str | Path) -> Path:
    """A task file from a path, or from a name: ``NAME.toml`` in the current folder, then in
    the folders of :func:`task_search_path`.

    Raises:
        ScenarioError: no such file; the message lists the known names and the folders.
    """
    path = path_arg(name_or_path, "task")
    if path.is_file():
        return path
    for folder in [Path.cwd(), *task_search_path()]:
        candidate = folder / f"{name_or_path}.toml"
        if candidate.is_file():
            return candidate
    folders = ", ".join(str(p) for p in task_search_path())
    raise ScenarioError(
        str(name_or_path),
        "",
        f"no such task file. Give a path to a .toml file or one of: {', '.join(known_tasks())} "
        f"(from {folders}; add folders with COOP_QP_TASK_PATH).",
    )


@dataclass(frozen=True)
class Pose:
    """A placement given as translation [m] and roll-pitch-yaw [rad]."""

    xyz: np.ndarray
    rpy: np.ndarray

    def se3(self) -> pin.SE3:
        return se3(self.xyz, self.rpy)


@dataclass(frozen=True)
class ArmSpec:
    """One ``[[robots]]`` entry."""

    name: str
    model: str
    base: Pose
    grasp: Pose  # hand frame in the object frame
    q0: np.ndarray | None = None  # [rad]; None: solved by IK from the grasp
    pad: ContactPad | None = None  # grasp.type = "contact": the friction pad; None: a weld


GRASP_TYPES = ("weld", "contact")


@dataclass(frozen=True)
class SineSpec:
    """One sine of a ``sines`` trajectory."""

    axis: str  # x, y, z (translation) or rx, ry, rz (rotation vector)
    amplitude: float  # [m] or [rad]
    frequency: float  # [Hz]


SINE_AXES = ("x", "y", "z", "rx", "ry", "rz")
TRAJECTORY_TYPES = ("min_jerk", "hold", "sines")


@dataclass(frozen=True)
class TrajectorySpec:
    """``[trajectory]``: ``min_jerk`` (displacement, start, time), ``hold``, or ``sines``."""

    type: str = "hold"
    displacement: Pose | None = None
    start: float = 0.0  # [s]
    time: float = 1.0  # [s]
    sines: tuple[SineSpec, ...] = ()
    ramp: float = 1.0  # [s] fade-in of the sines


@dataclass(frozen=True)
class ControllerSpec:
    """``[controller]``: a type, an allocator (used where the type shares ``F_o``; also what
    ``--controller augmented_object`` uses on a task of another type) and the type's
    parameters, parsed into its parameter dataclass."""

    type: str
    allocator: str
    params: Any


@dataclass(frozen=True)
class Scenario:
    """A validated task file.

    ``perturbations`` is its ``[perturbations]`` table (:mod:`coop_qp.scenario.perturbations`;
    default: none, the ideal run); ``dataclasses.replace(scenario, perturbations=
    scenario.perturbations.with_seed(k))`` (what ``coop_qp.run(..., seed=k)`` does) changes
    only its seed.
    """

    name: str
    description: str
    duration: float  # [s]
    dt: float  # [s] control and simulation step
    object: RigidObject  # the truth, simulated by MuJoCo
    object_pose: Pose
    arms: tuple[ArmSpec, ...]
    trajectory: TrajectorySpec
    controller: ControllerSpec
    belief: InertialParameters  # what the controller assumes (default: the truth)
    path: Path | None = None
    limits: StatusLimits = StatusLimits()  # what the run status checks ([limits])
    perturbations: Perturbations = Perturbations()  # [perturbations]; default: none
    overrides: tuple[tuple[str, Any], ...] = ()  # (dotted field, value) set over the file's

    @property
    def ticks(self) -> int:
        return int(round(self.duration / self.dt))


class _Reader:
    """Pops and checks fields of one TOML table, naming the file and field on error."""

    def __init__(self, path: str | Path, table: Any, prefix: str) -> None:
        if not isinstance(table, dict):
            raise ScenarioError(path, prefix.rstrip("."), f"must be a table, got {table!r}.")
        self.path, self.table, self.prefix = path, table, prefix

    def key(self, name: str) -> str:
        return f"{self.prefix}{name}"

    def has(self, name: str) -> bool:
        return name in self.table

    def get(self, name: str, tp: Any, default: Any = ..., **meta: Any) -> Any:
        if name not in self.table:
            if default is ...:
                raise ScenarioError(self.path, self.key(name), "required field is missing.")
            return default
        return convert(self.path, self.key(name), self.table[name], tp, meta)

    def table_of(self, name: str) -> _Reader:
        return _Reader(self.path, self.table.get(name, {}), f"{self.prefix}{name}.")

    def pose(self, name: str, default: Any = ...) -> Pose:
        if name not in self.table and default is not ...:
            return default
        r = self.table_of(name)
        if name not in self.table:
            raise ScenarioError(self.path, self.key(name), "required field is missing.")
        r.done({"xyz", "rpy"})
        xyz = r.get("xyz", np.ndarray, np.zeros(3), length=3, unit="m")
        if np.any(np.abs(xyz) > MAX_DISTANCE):
            raise ScenarioError(
                self.path,
                r.key("xyz"),
                f"must lie within {MAX_DISTANCE:g} m of the origin, got {xyz.tolist()}.",
            )
        rpy = r.get("rpy", np.ndarray, np.zeros(3), length=3, unit="rad")
        if np.any(np.abs(rpy) > 100.0):
            raise ScenarioError(
                self.path, r.key("rpy"), f"must be angles within +-100 rad, got {rpy.tolist()}."
            )
        return Pose(xyz=xyz, rpy=rpy)

    def done(self, allowed: set[str]) -> None:
        unknown_keys(self.path, self.prefix, self.table, allowed)


def _inertia(r: _Reader, name: str, mass: float, size: np.ndarray | None) -> np.ndarray | None:
    if not r.has(name):
        return None if size is None else box_inertia(mass, size)
    value = r.table[name]
    arr = np.array(value, dtype=object)
    if arr.shape == (3,):
        I = np.diag(r.get(name, np.ndarray, length=3, unit="kg m^2"))
    elif arr.shape == (3, 3):
        rows = [
            convert(r.path, f"{r.key(name)}[{i}]", list(row), np.ndarray, {"length": 3})
            for i, row in enumerate(value)
        ]
        I = np.array(rows)
    else:
        raise ScenarioError(
            r.path,
            r.key(name),
            f"must be 3 principal moments [Ixx, Iyy, Izz] or a 3x3 matrix [kg m^2], got {value!r}.",
        )
    return I


def _inertial(r: _Reader, mass: float, com: np.ndarray, inertia: np.ndarray) -> InertialParameters:
    try:
        return InertialParameters(mass, com, inertia)
    except ValueError as exc:
        raise ScenarioError(
            r.path, r.prefix.rstrip("."), f"{exc} Fix 'mass', 'com' or 'inertia'."
        ) from exc


def _controller(c: _Reader, n_arms: int) -> ControllerSpec:
    """``[controller]``: the type and allocator checked against the registries, the type's
    parameters parsed into its dataclass (once: the assembly uses them as they are)."""
    ctype = c.get("type", str, "augmented_object")
    try:
        entry = controller_entry(ctype)
    except UnknownNameError as exc:
        raise ScenarioError(c.path, c.key("type"), f"{exc}") from exc
    if entry.max_arms is not None and n_arms > entry.max_arms:
        raise ScenarioError(
            c.path,
            c.key("type"),
            f"the {ctype!r} controller handles at most {entry.max_arms} arms, the task has "
            f"{n_arms}; choose another controller or remove arms.",
        )
    allocator = c.get("allocator", str, "alpha")
    try:
        allocator_entry(allocator)
    except UnknownNameError as exc:
        raise ScenarioError(c.path, c.key("allocator"), f"{exc}") from exc
    table = {k: v for k, v in c.table.items() if k not in ("type", "allocator")}
    params: Any = from_table(entry.params, table, c.path, c.prefix)
    return ControllerSpec(type=ctype, allocator=allocator, params=params)


_PAD_FIELDS = {"type", "size", "friction", "torsional", "thickness"}


def _grasp_pose(r: _Reader) -> Pose:
    """``robots[k].grasp``'s placement (its other fields are the pad's, :func:`_pad`)."""
    g = r.table_of("grasp")
    if not r.has("grasp"):
        raise ScenarioError(r.path, r.key("grasp"), "required field is missing.")
    g.done({"xyz", "rpy"} | _PAD_FIELDS)
    return Pose(
        xyz=g.get("xyz", np.ndarray, np.zeros(3), length=3, unit="m"),
        rpy=g.get("rpy", np.ndarray, np.zeros(3), length=3, unit="rad"),
    )


def _pad(r: _Reader, box: np.ndarray) -> ContactPad | None:
    """``robots[k].grasp.type = "contact"``: the pad, on a face of the box with the hand's z
    axis along the inward normal; ``"weld"`` (default): None."""
    g = r.table_of("grasp")
    gtype = g.get("type", str, "weld")
    if gtype not in GRASP_TYPES:
        raise ScenarioError(
            r.path, g.key("type"), f"got {gtype!r}; allowed: {', '.join(GRASP_TYPES)}."
        )
    if gtype == "weld":
        extra = sorted(set(g.table) & (_PAD_FIELDS - {"type"}))
        if extra:
            raise ScenarioError(
                r.path, g.key(extra[0]), 'is a pad field: set type = "contact" to use it.'
            )
        return None
    size = g.get("size", np.ndarray, np.array(DEFAULT_PAD_SIZE), length=2, positive=True, unit="m")
    pad = ContactPad(
        size=(float(size[0]), float(size[1])),
        friction=g.get("friction", float, DEFAULT_PAD_FRICTION, positive=True, unit="-"),
        torsional=g.get("torsional", float, 0.0, nonnegative=True, unit="m"),
        thickness=g.get("thickness", float, 0.01, positive=True, unit="m"),
    )
    pose = _grasp_pose(r).se3()
    z = pose.rotation[:, 2]
    k = int(np.argmax(np.abs(z)))
    outward = -np.sign(z[k])
    if abs(z[k]) < 0.999 or abs(pose.translation[k] - outward * box[k] / 2) > 1e-3:
        raise ScenarioError(
            r.path,
            g.key("xyz"),
            f"a contact grasp puts the pad centre on a face of the box with the hand's z axis "
            f"into the box; the hand is at {pose.translation.tolist()} with z axis "
            f"{np.round(z, 3).tolist()} (box edges {box.tolist()} m).",
        )
    # The pad lies flat on that face: its footprint must be on the face, or the contact
    # (and the cone the controllers plan with) would be a rectangle that does not exist.
    R, p = pose.rotation, pose.translation
    in_face = [i for i in range(3) if i != k]
    half = 0.5 * np.asarray(pad.size)
    for sx in (-1.0, 1.0):
        for sy in (-1.0, 1.0):
            corner = p + sx * half[0] * R[:, 0] + sy * half[1] * R[:, 1]
            if np.any(np.abs(corner[in_face]) > box[in_face] / 2 + 1e-6):
                raise ScenarioError(
                    r.path,
                    g.key("size"),
                    f"the pad ({pad.size[0]:g} x {pad.size[1]:g} m) centred at "
                    f"{np.round(p, 4).tolist()} reaches past the edge of the box face it is on "
                    f"({box[in_face[0]]:g} x {box[in_face[1]]:g} m); give a smaller pad or "
                    f"move its centre.",
                )
    return pad


def _timing(top: _Reader) -> tuple[float, float]:
    """``duration`` and ``dt`` [s]: positive, at least one step, a log that fits in memory."""
    duration = top.get("duration", float, positive=True, unit="s")
    dt = top.get("dt", float, 1e-3, positive=True, unit="s")
    if dt > duration:
        raise ScenarioError(
            top.path, "dt", f"the step {dt} s is longer than the duration {duration} s."
        )
    try:
        tick_count(duration, dt)
    except ValueError as exc:
        raise ScenarioError(top.path, "duration", str(exc)) from exc
    return duration, dt


def _object(o: _Reader) -> tuple[RigidObject, Pose]:
    """``[object]``: the true box (mass, size, centre of mass, inertia) and its pose."""
    o.done({"mass", "size", "com", "inertia", "pose"})
    mass = o.get("mass", float, positive=True, unit="kg")
    size = o.get("size", np.ndarray, length=3, positive=True, unit="m")
    com = o.get("com", np.ndarray, np.zeros(3), length=3, unit="m")
    inertia = _inertia(o, "inertia", mass, size)
    truth = _inertial(o, mass, com, inertia)  # type: ignore[arg-type]
    return RigidObject(size=size, inertial=truth), o.pose("pose")


def _arms(path: str | Path, robots: Any, size: np.ndarray) -> list[ArmSpec]:
    """``[[robots]]``: at least two, known models, unique names, a grasp (weld or pad) each."""
    if not isinstance(robots, list) or len(robots) < 2:
        raise ScenarioError(path, "robots", "needs at least two [[robots]] entries.")
    models = known_robots()
    arms = []
    for k, entry in enumerate(robots):
        r = _Reader(path, entry, f"robots[{k}].")
        r.done({"name", "model", "base", "grasp", "q0"})
        model = r.get("model", str)
        if model not in models:
            raise ScenarioError(
                path, r.key("model"), f"unknown robot model {model!r}; known: {', '.join(models)}."
            )
        arms.append(
            ArmSpec(
                name=r.get("name", str, f"{model}_{k}"),
                model=model,
                base=r.pose("base"),
                grasp=_grasp_pose(r),
                q0=r.get("q0", np.ndarray, None, unit="rad"),
                pad=_pad(r, size),
            )
        )
    names = [a.name for a in arms]
    if len(set(names)) != len(names):
        raise ScenarioError(path, "robots", f"arm names must be unique, got {names}.")
    return arms


def _trajectory(t: _Reader) -> TrajectorySpec:
    """``[trajectory]``: ``hold``, ``min_jerk`` (a displacement) or ``sines`` (entries)."""
    path = t.path
    t.done({"type", "displacement", "start", "time", "sines", "ramp"})
    ttype = t.get("type", str, "hold")
    if ttype not in TRAJECTORY_TYPES:
        raise ScenarioError(
            path, "trajectory.type", f"got {ttype!r}; allowed: {', '.join(TRAJECTORY_TYPES)}."
        )
    sines = []
    raw_sines = t.table.get("sines", [])
    if not isinstance(raw_sines, list):
        raise ScenarioError(
            path,
            "trajectory.sines",
            f"must be a list of tables [[trajectory.sines]] (axis, amplitude, frequency), got "
            f"{raw_sines!r}.",
        )
    for k, entry in enumerate(raw_sines):
        s = _Reader(path, entry, f"trajectory.sines[{k}].")
        s.done({"axis", "amplitude", "frequency"})
        axis = s.get("axis", str)
        if axis not in SINE_AXES:
            raise ScenarioError(
                path, s.key("axis"), f"got {axis!r}; allowed: {', '.join(SINE_AXES)}."
            )
        sines.append(
            SineSpec(
                axis,
                s.get("amplitude", float, unit="m or rad"),
                s.get("frequency", float, positive=True, unit="Hz"),
            )
        )
    if ttype == "sines" and not sines:
        raise ScenarioError(
            path, "trajectory.sines", "a 'sines' trajectory needs [[trajectory.sines]] entries."
        )
    if ttype == "min_jerk" and not t.has("displacement"):
        raise ScenarioError(
            path,
            "trajectory.displacement",
            "a 'min_jerk' trajectory needs a displacement = {xyz, rpy}.",
        )
    return TrajectorySpec(
        type=ttype,
        displacement=t.pose("displacement", None),
        start=t.get("start", float, 0.0, nonnegative=True, unit="s"),
        time=t.get("time", float, 1.0, positive=True, unit="s"),
        sines=tuple(sines),
        ramp=t.get("ramp", float, 1.0, nonnegative=True, unit="s"),
    )


def _belief(b: _Reader, truth: InertialParameters) -> InertialParameters:
    """``[belief]``: what the controllers assume; unset fields default to the truth (an
    unset inertia scales the true one with the believed mass)."""
    b.done({"mass", "com", "inertia"})
    bmass = b.get("mass", float, truth.mass, positive=True, unit="kg")
    bcom = b.get("com", np.ndarray, truth.com, length=3, unit="m")
    binertia = _inertia(b, "inertia", bmass, None)
    if binertia is None:
        binertia = truth.inertia * (bmass / truth.mass)
    return _inertial(b, bmass, bcom, binertia)


def parse_scenario(
    data: dict[str, Any],
    path: str | Path = "<task>",
    overrides: Mapping[str, Any] | None = None,
) -> Scenario:
    """Validate a parsed TOML document into a :class:`Scenario` (one reader per table).

    Args:
        data: the parsed TOML, with ``overrides`` already applied
            (:func:`coop_qp.scenario.overrides.apply_overrides`).
        path: the task file, for messages and provenance.
        overrides: the dotted fields and values set over the file, recorded in the scenario
            and named in every error message.

    Raises:
        ScenarioError: a field is missing, unknown or out of its domain; the message names
            the file, the field and what is allowed (and the overrides, if any).
    """
    if not overrides:
        return _parse(data, path)
    try:
        scenario = _parse(data, path)
    except ScenarioError as exc:
        from coop_qp.scenario.overrides import with_overrides_named

        raise with_overrides_named(exc, overrides) from exc
    return dataclasses.replace(scenario, overrides=tuple(overrides.items()))


def _parse(data: dict[str, Any], path: str | Path) -> Scenario:
    top = _Reader(path, data, "")
    top.done(
        {
            "name",
            "description",
            "duration",
            "dt",
            "object",
            "robots",
            "trajectory",
            "controller",
            "belief",
            "limits",
            "perturbations",
        }
    )
    name = top.get("name", str, Path(str(path)).stem)
    description = top.get("description", str, "")
    duration, dt = _timing(top)
    if not top.has("object"):
        raise ScenarioError(path, "object", "required table is missing.")
    obj, object_pose = _object(top.table_of("object"))
    arms = _arms(path, data.get("robots"), obj.size)
    trajectory = _trajectory(top.table_of("trajectory"))
    controller = _controller(top.table_of("controller"), len(arms))
    belief = _belief(top.table_of("belief"), obj.inertial) if top.has("belief") else obj.inertial
    limits = StatusLimits()
    if top.has("limits"):
        lim = top.table_of("limits")  # checks that it is a table
        limits = from_table(StatusLimits, lim.table, path, "limits.")
    perturbations = (
        parse_perturbations(data["perturbations"], path, obj.size)
        if top.has("perturbations")
        else Perturbations()
    )
    scenario = Scenario(
        name=name,
        description=description,
        duration=duration,
        dt=dt,
        object=obj,
        object_pose=object_pose,
        arms=tuple(arms),
        trajectory=trajectory,
        controller=controller,
        belief=belief,
        path=Path(path) if path != "<task>" else None,
        limits=limits,
        perturbations=perturbations,
    )
    return scenario


def read_task_data(path: Path) -> dict[str, Any]:
    """The parsed TOML of a task file (bounded: :func:`coop_qp.bounds.read_toml`).

    Raises:
        ScenarioError: the file cannot be read, is not TOML, or holds what no task may (an
            integer beyond 64 bits, arrays nested too deeply); the message names the file.
    """
    try:
        return read_toml(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(
            path, "", f"not valid TOML: {exc}. Fix the syntax at that line."
        ) from exc
    except ValueError as exc:  # UnicodeDecodeError included
        raise ScenarioError(path, "", f"cannot be read as a task: {exc}") from exc
    except OSError as exc:
        raise ScenarioError(path, "", f"cannot read the file: {exc}.") from exc


def load_scenario(name_or_path: str | Path, overrides: Mapping[str, Any] | None = None) -> Scenario:
    """Read and validate a task file given by path or by name (:func:`find_task`).

    Args:
        name_or_path: a path to a ``.toml`` file, or a task name.
        overrides: dotted fields and values set over the file's, e.g.
            ``{"object.mass": 3.5, "controller.type": "qp"}`` (``--set`` on the command
            line; the paths of ``stress --vary``, ``*`` for every entry of a list); the task
            with them is validated like a file and they are recorded in the scenario.

    Raises:
        ScenarioError: no such task, the file cannot be read, or the task is invalid.
    """
    path = find_task(name_or_path)
    data = read_task_data(path)
    if overrides:
        from coop_qp.scenario.overrides import apply_overrides

        data = apply_overrides(data, overrides, path)
    return parse_scenario(data, path, overrides)
