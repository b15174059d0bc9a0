"""Errors raised by coop_qp.

Every error is a :class:`CoopQPError`. Subclasses carry the offending data so that a
caller (or a sweep) can report it, and their message names the problem and the fix.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from pathlib import Path

from coop_qp.text import safe_text


def _suggest(name: str, known: Iterable[str]) -> str:
    known = sorted(known)
    close = difflib.get_close_matches(name, known, n=1)
    hint = f" Did you mean {close[0]!r}?" if close else ""
    return f"Known: {', '.join(known)}.{hint}"


def _length(metres: float) -> str:
    """A distance for a message, in mm, with enough digits never to read as 0.0."""
    return f"{metres * 1e3:.1f} mm" if metres >= 1e-3 else f"{metres * 1e3:.2g} mm"


class CoopQPError(Exception):
    """Root of every error raised by coop_qp."""


class RobotDataError(CoopQPError):
    """The ``example-robot-data`` files cannot be found or read."""


class MeshNotFoundError(RobotDataError):
    """A mesh a URDF names does not resolve to a file."""

    def __init__(self, urdf: Path, link: str, uri: str, searched: Iterable[Path]) -> None:
        self.urdf = Path(urdf)
        self.link = link
        self.uri = uri
        self.searched = [str(p) for p in searched]
        super().__init__(
            f"{self.urdf}: link {link!r} names mesh {uri!r}, which is not a file. Package "
            f"folders searched: {', '.join(self.searched) or '(none)'}. Add the folder that "
            f"holds the package to 'package_dirs' in the robot file or to ROS_PACKAGE_PATH, "
            f"or its install prefix to AMENT_PREFIX_PATH."
        )


class UnknownRobotError(CoopQPError):
    """A robot model name is not defined in any robots/ folder."""

    def __init__(self, name: str, known: Iterable[str], searched: Iterable[Path]) -> None:
        self.name = name
        self.known = sorted(known)
        self.searched = [str(p) for p in searched]
        super().__init__(
            f"unknown robot model {name!r}. {_suggest(name, self.known)} "
            f"To add one, put a file '{name}.toml' in one of: {', '.join(self.searched)}."
        )


class RobotDefinitionError(CoopQPError):
    """A robot definition file is malformed; the message names the file and the field."""


class InputError(CoopQPError, ValueError):
    """A value given to the Python API or on the command line is out of its domain.

    Also a :class:`ValueError`, so callers that caught the bare ``ValueError`` of earlier
    releases keep working.
    """


class OptionError(InputError):
    """A command-line option (or the matching :func:`coop_qp.run` argument) is invalid."""

    def __init__(self, option: str, problem: str) -> None:
        self.option = option
        self.problem = problem
        super().__init__(f"{option}: {problem}")


class StateError(InputError):
    """A joint state given to a robot has the wrong size or non-finite values."""


class RunLogError(CoopQPError):
    """A saved run log cannot be read: names the file and what is wrong with it."""

    def __init__(self, path: str | Path, problem: str) -> None:
        self.path = str(path)
        self.problem = problem
        super().__init__(f"run log {self.path}: {problem}")


class ViewerError(CoopQPError):
    """The live viewer (Meshcat) cannot start, e.g. no free port."""


class UnknownFrameError(CoopQPError):
    """A frame name does not exist in a robot model."""

    def __init__(self, frame: str, robot: str, known: Iterable[str]) -> None:
        self.frame = frame
        self.robot = robot
        self.known = sorted(known)
        super().__init__(f"robot {robot!r} has no frame {frame!r}. {_suggest(frame, self.known)}")


class UnknownNameError(CoopQPError):
    """A controller or allocator name that no registry knows; lists the known names."""

    def __init__(self, kind: str, name: str, known: Iterable[str]) -> None:
        self.kind = kind
        self.name = name
        self.known = sorted(known)
        super().__init__(f"unknown {kind} {name!r}. {_suggest(name, self.known)}")


class AllocatorNotUsedError(CoopQPError):
    """An allocator was named for a controller that does not share ``F_o`` through one."""

    def __init__(self, controller: str, allocator: str, allocating: Iterable[str]) -> None:
        self.controller = controller
        self.allocator = allocator
        self.allocating = sorted(allocating)
        super().__init__(
            f"controller {controller!r} does not use an allocator, so allocator {allocator!r} "
            f"would be ignored. Controllers that use one: {', '.join(self.allocating)}. "
            f"Drop the allocator, or choose one of those controllers."
        )


class PluginError(CoopQPError):
    """A third-party entry point (controller or allocator) cannot be loaded or is malformed."""


class ScenarioError(CoopQPError):
    """A task (scenario) file is malformed: names the file, the field and what is allowed."""

    def __init__(self, path: str | Path, field: str, problem: str) -> None:
        self.path = str(path)
        self.field = field
        self.problem = problem
        where = (
            f"{safe_text(self.path)}: field '{safe_text(field)}'" if field else safe_text(self.path)
        )
        super().__init__(f"{where}: {problem}")


class UnreachableGraspError(CoopQPError):
    """Inverse kinematics found no joint configuration that reaches a grasp."""

    def __init__(self, robot: str, position_error: float, orientation_error: float) -> None:
        self.robot = robot
        self.position_error = position_error
        self.orientation_error = orientation_error
        super().__init__(
            f"the grasp of robot {robot!r} is unreachable: the closest configuration within the "
            f"joint limits misses it by {_length(position_error)} and "
            f"{orientation_error:.3g} rad. Move the arm's base closer to the object, change the "
            f"grasp, or give 'q0' explicitly."
        )


class SingularConfigurationError(CoopQPError):
    """A matrix the controller must invert is (numerically) singular."""

    def __init__(self, what: str, condition_number: float, robot: str | None = None) -> None:
        self.what = what
        self.condition_number = condition_number
        self.robot = robot
        who = f" of robot {robot!r}" if robot else ""
        super().__init__(
            f"{what}{who} is singular (condition number {condition_number:.3g}): the arm is at or "
            f"near a kinematic singularity and the controller cannot invert it. Choose a grasp or "
            f"base pose that keeps the arm away from full stretch and aligned wrist axes."
        )


class ModelMismatchError(CoopQPError):
    """Pinocchio and MuJoCo models of the same robot disagree."""


class OutputPathError(CoopQPError):
    """An output path cannot be written; names the path, what it is for and the fix."""

    def __init__(self, path: str | Path, what: str, problem: str) -> None:
        self.path = str(path)
        self.what = what
        super().__init__(f"{what} {self.path}: {problem}.")


class SolverError(CoopQPError):
    """A QP solver failed or returned an answer that is not a solution."""


class OptionalDependencyError(CoopQPError):
    """An optional dependency (e.g. meshcat) is missing."""


class SweepSpecError(CoopQPError):
    """A sweep or stress specification (field, values, range, strategies) is malformed; the
    message names what was given, what is expected and an example."""

    def __init__(self, what: str, given: str, problem: str) -> None:
        self.what = what
        self.given = given
        super().__init__(f"{what} {given!r}: {problem}")


class StoreError(CoopQPError):
    """A run store (``--out`` of sweep and stress) cannot be used: names the file and why."""

    def __init__(self, path: str | Path, problem: str) -> None:
        self.path = str(path)
        self.problem = problem
        super().__init__(f"store {self.path}: {problem}.")


class WorkerLostError(CoopQPError):
    """A worker process or the cluster's scheduler went away in the middle of a study."""


class SceneModelError(CoopQPError):
    """MuJoCo refuses to compile the scene built from a task's values (e.g. a mass so small
    that the inertia is not positive definite)."""


class AllocationError(CoopQPError):
    """An allocator returned something that is not an allocation of the team's arms."""
