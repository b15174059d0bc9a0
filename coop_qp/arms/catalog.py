"""Robot definitions: one TOML file per arm model in a ``robots/`` folder.

A definition says which URDF to load (a path relative to the definition file, an absolute
path, a ``package://`` URI, or a file of ``example-robot-data``'s ``robots/`` folder), the
folders holding the ROS packages its meshes live in, the end-effector frame, the joints to
lock, a home posture and optional limit overrides. A user adds a robot by adding a file to
``robots/`` (or to a folder named in ``COOP_QP_ROBOT_PATH``); see ``docs/robots.md``.
"""

from __future__ import annotations

import functools
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from coop_qp.exceptions import RobotDefinitionError, UnknownRobotError

_PACKAGE_DIR = Path(__file__).resolve().parents[1]  # coop_qp/


def robot_search_path() -> list[Path]:
    """Folders searched for robot definitions, first match wins.

    ``COOP_QP_ROBOT_PATH`` (``os.pathsep``-separated), then the repository's ``robots/``,
    then the copy packaged in a wheel.
    """
    paths = [Path(p) for p in os.environ.get("COOP_QP_ROBOT_PATH", "").split(os.pathsep) if p]
    for candidate in (_PACKAGE_DIR.parent / "robots", _PACKAGE_DIR / "_data" / "robots"):
        if candidate.is_dir():
            paths.append(candidate)
    return paths


@dataclass(frozen=True)
class LimitOverrides:
    """Per-joint limits given in a definition file; ``None`` keeps the URDF's value."""

    torque: np.ndarray | None = None  # [N m] or [N]
    velocity: np.ndarray | None = None  # [rad/s] or [m/s]
    position_lower: np.ndarray | None = None  # [rad] or [m]
    position_upper: np.ndarray | None = None  # [rad] or [m]


@dataclass(frozen=True)
class RobotDefinition:
    """What a ``robots/<name>.toml`` file says about an arm model."""

    name: str
    description: str
    maker: str
    urdf: str  # see coop_qp.arms.packages.locate_urdf
    end_effector: str
    home: np.ndarray  # [rad], one value per actuated (not locked) joint
    locked_joints: dict[str, float] = field(default_factory=dict)
    limits: LimitOverrides = field(default_factory=LimitOverrides)
    source: Path | None = None
    package_dirs: tuple[Path, ...] = ()  # absolute folders that hold ROS packages


_FIELDS = {
    "name",
    "description",
    "maker",
    "urdf",
    "end_effector",
    "home",
    "locked_joints",
    "limits",
    "package_dirs",
}
_LIMIT_FIELDS = {"torque", "velocity", "position_lower", "position_upper"}


def _vector(path: Path, key: str, value: object) -> np.ndarray:
    if not isinstance(value, list) or not all(isinstance(x, int | float) for x in value):
        raise RobotDefinitionError(f"{path}: '{key}' must be a list of numbers, got {value!r}.")
    return np.array(value, dtype=float)


def parse_definition(path: Path) -> RobotDefinition:
    """Read and check one robot definition file."""
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise RobotDefinitionError(f"{path}: not valid TOML ({exc}).") from exc
    unknown = set(raw) - _FIELDS
    if unknown:
        raise RobotDefinitionError(
            f"{path}: unknown field(s) {sorted(unknown)}; allowed: {sorted(_FIELDS)}."
        )
    for key in ("urdf", "end_effector", "home"):
        if key not in raw:
            raise RobotDefinitionError(f"{path}: missing required field '{key}'.")
    limits_raw = raw.get("limits", {})
    unknown = set(limits_raw) - _LIMIT_FIELDS
    if unknown:
        raise RobotDefinitionError(
            f"{path}: unknown field(s) in [limits]: {sorted(unknown)}; allowed: "
            f"{sorted(_LIMIT_FIELDS)}."
        )
    limits = LimitOverrides(
        **{k: _vector(path, f"limits.{k}", v) for k, v in limits_raw.items()}  # type: ignore[arg-type]
    )
    locked = raw.get("locked_joints", {})
    if not isinstance(locked, dict):
        raise RobotDefinitionError(f"{path}: 'locked_joints' must be a table name = value.")
    dirs = raw.get("package_dirs", [])
    if not isinstance(dirs, list) or not all(isinstance(d, str) for d in dirs):
        raise RobotDefinitionError(
            f"{path}: 'package_dirs' must be a list of folder names, got {dirs!r}."
        )
    package_dirs = tuple((path.parent / d).resolve() for d in dirs)
    for given, folder in zip(dirs, package_dirs, strict=True):
        if not folder.is_dir():
            raise RobotDefinitionError(
                f"{path}: package_dirs entry {given!r} is not a folder (resolved to {folder}); "
                f"paths are relative to the robot file."
            )
    return RobotDefinition(
        name=str(raw.get("name", path.stem)),
        description=str(raw.get("description", "")),
        maker=str(raw.get("maker", "")),
        urdf=str(raw["urdf"]),
        end_effector=str(raw["end_effector"]),
        home=_vector(path, "home", raw["home"]),
        locked_joints={str(k): float(v) for k, v in locked.items()},
        limits=limits,
        source=path,
        package_dirs=package_dirs,
    )


@functools.cache
def _definitions(search: tuple[Path, ...]) -> dict[str, Path]:
    found: dict[str, Path] = {}
    for folder in search:
        for file in sorted(folder.glob("*.toml")):
            found.setdefault(file.stem, file)
    return found


def known_robots() -> list[str]:
    """Names of every robot model that a definition file provides."""
    return sorted(_definitions(tuple(robot_search_path())))


def robot_definition(name: str) -> RobotDefinition:
    """The definition of robot model ``name``.

    Raises:
        UnknownRobotError: no ``<name>.toml`` in the search path; the message lists the known ones.
    """
    search = tuple(robot_search_path())
    files = _definitions(search)
    if name not in files:
        raise UnknownRobotError(name, files, search)
    return parse_definition(files[name])
