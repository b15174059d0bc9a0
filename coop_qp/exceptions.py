"""Errors raised by coop_qp.

Every error is a :class:`CoopQPError`. Subclasses carry the offending data so that a
caller (or a sweep) can report it, and their message names the problem and the fix.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from pathlib import Path


def _suggest(name: str, known: Iterable[str]) -> str:
    known = sorted(known)
    close = difflib.get_close_matches(name, known, n=1)
    hint = f" Did you mean {close[0]!r}?" if close else ""
    return f"Known: {', '.join(known)}.{hint}"


class CoopQPError(Exception):
    """Root of every error raised by coop_qp."""


class RobotDataError(CoopQPError):
    """The ``example-robot-data`` files cannot be found or read."""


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
    """A robot definition file is malformed."""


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


class PluginError(CoopQPError):
    """A third-party entry point (controller or allocator) cannot be loaded or is malformed."""


class ScenarioError(CoopQPError):
    """A task (scenario) file is malformed: names the file, the field and what is allowed."""

    def __init__(self, path: str | Path, field: str, problem: str) -> None:
        self.path = str(path)
        self.field = field
        self.problem = problem
        where = f"{self.path}: field '{field}'" if field else self.path
        super().__init__(f"{where}: {problem}")


class UnreachableGraspError(CoopQPError):
    """Inverse kinematics found no joint configuration that reaches a grasp."""

    def __init__(self, robot: str, position_error: float, orientation_error: float) -> None:
        self.robot = robot
        self.position_error = position_error
        self.orientation_error = orientation_error
        super().__init__(
            f"the grasp of robot {robot!r} is unreachable: the closest configuration within the "
            f"joint limits misses it by {position_error * 1e3:.1f} mm and "
            f"{orientation_error:.3f} rad. Move the arm's base closer to the object, change the "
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


class InfeasibleProblemError(SolverError):
    """A QP has no solution; carries the problem and the violated constraints."""

    def __init__(self, message: str, violated: Iterable[str] = (), problem: object = None) -> None:
        self.violated = list(violated)
        self.problem = problem
        super().__init__(message)


class OptionalDependencyError(CoopQPError):
    """An optional dependency (e.g. meshcat) is missing."""


class SweepSpecError(CoopQPError):
    """A sweep or stress specification (field, values, range, strategies) is malformed; the
    message names what was given, what is expected and an example."""

    def __init__(self, what: str, given: str, problem: str) -> None:
        self.what = what
        self.given = given
        super().__init__(f"{what} {given!r}: {problem}")
