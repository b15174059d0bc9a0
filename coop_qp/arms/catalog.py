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

from coop_qp.bounds import read_toml
from coop_qp.exceptions import RobotDefinitionError, UnknownRobotError

_PACKAGE_DIR = Path(__file__).resolve().parents[1]  # coop_qp/


def source_checkout_folder(name: str) -> Path | None:
    """The ``tasks/`` or ``robots/`` folder of the source checkout coop_qp runs from (an
    editable install), or None when coop_qp is installed (the folder beside the package is
    then ``site-packages``, whose stray files must not shadow the packaged ones)."""
    root = _PACKAGE_DIR.parent
    folder = root / name
    if (root / "pyproject.toml").is_file() and folder.is_dir():
        return folder
    return None


def package_data_folder(name: str) -> Path | None:
    """The copy of ``tasks/`` or ``robots/`` that a wheel ships inside the package."""
    folder = _PACKAGE_DIR / "_data" / name
    return folder if folder.is_dir() else None


def env_folders(variable: str) -> list[Path]:
    """The folders of an ``os.pathsep``-separated environment variable, in order."""
    return [Path(p) for p in os.environ.get(variable, "").split(os.pathsep) if p]


def robot_search_path() -> list[Path]:
    """Folders searched for robot definitions, first match wins.

    The user's folders first (``COOP_QP_ROBOT_PATH``, ``os.pathsep``-separated), then the
    source checkout's ``robots/`` (editable install), then the copy packaged in the wheel.
    """
    paths = env_folders("COOP_QP_ROBOT_PATH")
    for candidate in (source_checkout_folder("robots"), package_data_folder("robots")):
        if candidate is not None:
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
    xacro_args: dict[str, str] = field(default_factory=dict)  # when urdf is a .xacro file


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
    "xacro_args",
}
_LIMIT_FIELDS = {"torque", "velocity", "position_lower", "position_upper"}


def _fail(path: Path, key: str, problem: str) -> RobotDefinitionError:
    where = f"{path}: field '{key}'" if key else str(path)
    return RobotDefinitionError(f"{where}: {problem}")


def _vector(path: Path, key: str, value: object, positive: bool = False) -> np.ndarray:
    """A list of numbers [SI]: no NaN; with ``positive``, finite and > 0."""
    if not isinstance(value, list) or not all(
        isinstance(x, int | float) and not isinstance(x, bool) for x in value
    ):
        raise _fail(path, key, f"must be a list of numbers, got {value!r}.")
    arr = np.array(value, dtype=float)
    if arr.size == 0:
        raise _fail(path, key, "must not be empty.")
    if np.any(np.isnan(arr)):
        raise _fail(path, key, f"must not contain NaN, got {value!r}.")
    if positive and not np.all(np.isfinite(arr) & (arr > 0)):
        raise _fail(path, key, f"must be positive and finite, got {value!r}.")
    return arr


def _string(path: Path, raw: dict[str, object], key: str, default: str | None = None) -> str:
    if key not in raw:
        if default is None:
            raise _fail(path, key, "required field is missing.")
        return default
    value = raw[key]
    if not isinstance(value, str) or (default is None and not value):
        raise _fail(path, key, f"must be a non-empty string, got {value!r}.")
    return value


def parse_definition(path: Path) -> RobotDefinition:
    """Read and check one robot definition file.

    Raises:
        RobotDefinitionError: unreadable or invalid TOML, an unknown or missing field, or a
            field of the wrong type or range; the message names the file and the field.
    """
    try:
        raw = read_toml(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise RobotDefinitionError(f"{path}: not valid TOML ({exc}).") from exc
    except (OSError, ValueError) as exc:  # UnicodeDecodeError is a ValueError
        raise RobotDefinitionError(f"{path}: cannot be read ({exc}).") from exc
    unknown = set(raw) - _FIELDS
    if unknown:
        raise RobotDefinitionError(
            f"{path}: unknown field(s) {sorted(unknown)}; allowed: {sorted(_FIELDS)}."
        )
    if "home" not in raw:
        raise _fail(path, "home", "required field is missing.")
    limits_raw = raw.get("limits", {})
    if not isinstance(limits_raw, dict):
        raise _fail(
            path,
            "limits",
            f"must be a table [limits] with any of {sorted(_LIMIT_FIELDS)}, got {limits_raw!r}.",
        )
    unknown = set(limits_raw) - _LIMIT_FIELDS
    if unknown:
        raise RobotDefinitionError(
            f"{path}: unknown field(s) in [limits]: {sorted(unknown)}; allowed: "
            f"{sorted(_LIMIT_FIELDS)}."
        )
    limits = LimitOverrides(
        **{  # type: ignore[arg-type]
            k: _vector(path, f"limits.{k}", v, positive=k in ("torque", "velocity"))
            for k, v in limits_raw.items()
        }
    )
    locked = raw.get("locked_joints", {})
    if not isinstance(locked, dict):
        raise _fail(path, "locked_joints", f"must be a table name = value, got {locked!r}.")
    for k, v in locked.items():
        if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
            raise _fail(
                path, f"locked_joints.{k}", f"must be a finite joint position [rad], got {v!r}."
            )
    home = _vector(path, "home", raw["home"])
    if not np.all(np.isfinite(home)):
        raise _fail(path, "home", f"must be finite [rad], got {raw['home']!r}.")
    dirs = raw.get("package_dirs", [])
    if not isinstance(dirs, list) or not all(isinstance(d, str) for d in dirs):
        raise _fail(path, "package_dirs", f"must be a list of folder names, got {dirs!r}.")
    try:
        package_dirs = tuple((path.parent / d).resolve() for d in dirs)
    except (OSError, RuntimeError) as exc:  # RuntimeError: a loop of symbolic links
        raise _fail(path, "package_dirs", f"an entry cannot be resolved: {exc}.") from exc
    for given, folder in zip(dirs, package_dirs, strict=True):
        if not folder.is_dir():
            raise _fail(
                path,
                "package_dirs",
                f"entry {given!r} is not a folder (resolved to {folder}); paths are relative "
                f"to the robot file.",
            )
    xacro_args = raw.get("xacro_args", {})
    if not isinstance(xacro_args, dict) or not all(
        isinstance(v, str | int | float) for v in xacro_args.values()
    ):
        raise _fail(
            path,
            "xacro_args",
            f"must be a table of xacro arguments name = value, got {xacro_args!r}.",
        )
    urdf = _string(path, raw, "urdf")
    if xacro_args and not urdf.endswith(".xacro"):
        raise _fail(
            path, "xacro_args", f"applies to a .xacro file only; 'urdf' = {urdf!r} is not one."
        )
    return RobotDefinition(
        name=_string(path, raw, "name", path.stem),
        description=_string(path, raw, "description", ""),
        maker=_string(path, raw, "maker", ""),
        urdf=urdf,
        end_effector=_string(path, raw, "end_effector"),
        home=home,
        locked_joints={str(k): float(v) for k, v in locked.items()},
        limits=limits,
        source=path,
        package_dirs=package_dirs,
        xacro_args={str(k): _xacro_value(v) for k, v in xacro_args.items()},
    )


def _xacro_value(value: str | int | float) -> str:
    """A xacro argument as the command line writes it (``true``, ``0.5``, ``ur5``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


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
