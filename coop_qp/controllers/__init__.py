"""Controllers, one per file, and the registry that makes them selectable by name.

A registry entry says which parameter dataclass reads the ``[controller]`` table, whether
the controller uses an allocator, and how to build it from a team and a trajectory.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from coop_qp.allocators import ALLOCATORS, Allocator
from coop_qp.controllers.augmented_object import AugmentedObjectController, AugmentedObjectParams
from coop_qp.controllers.controller import Controller, ControlOutput
from coop_qp.exceptions import ScenarioError
from coop_qp.models.team import Team
from coop_qp.models.trajectory import Trajectory
from coop_qp.params import from_table

if TYPE_CHECKING:
    from coop_qp.scenario.task_file import Scenario


@dataclass(frozen=True)
class ControllerEntry:
    """How to build one controller type.

    ``build(team, trajectory, allocator_or_None, params, scenario) -> Controller``.
    """

    params: type
    build: Callable[[Team, Trajectory, Allocator | None, Any, Scenario], Controller]
    uses_allocator: bool = False
    summary: str = ""


CONTROLLERS: dict[str, ControllerEntry] = {}


def register_controller(name: str, entry: ControllerEntry) -> None:
    """Make a controller selectable as ``[controller] type = name`` and ``--controller name``."""
    CONTROLLERS[name] = entry


def _build_augmented_object(
    team: Team, trajectory: Trajectory, allocator: Allocator | None, params: Any, scenario: Any
) -> Controller:
    if allocator is None:
        raise ValueError("the augmented-object controller needs an allocator")
    return AugmentedObjectController(team, trajectory, allocator, params)


register_controller(
    "augmented_object",
    ControllerEntry(
        params=AugmentedObjectParams,
        build=_build_augmented_object,
        uses_allocator=True,
        summary="Khatib's augmented object, operational-space control with an allocator",
    ),
)


def _load_plugins() -> None:
    """Import optional controller modules that register themselves (adaptive, QP)."""
    import importlib

    for module in ("coop_qp.controllers.adaptive", "coop_qp.controllers.qp"):
        try:
            importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name != module:
                raise


def controller_entry(name: str, path: object = "<task>") -> ControllerEntry:
    _load_plugins()
    if name not in CONTROLLERS:
        raise ScenarioError(
            str(path),
            "controller.type",
            f"unknown controller {name!r}; known: {', '.join(sorted(CONTROLLERS))}.",
        )
    return CONTROLLERS[name]


def check_allocator(name: str, path: object = "<task>") -> None:
    _load_plugins()
    if name not in ALLOCATORS:
        raise ScenarioError(
            str(path),
            "controller.allocator",
            f"unknown allocator {name!r}; known: {', '.join(sorted(ALLOCATORS))}.",
        )


def controller_params(scenario: Scenario) -> Any:
    """The parsed parameters of the scenario's controller."""
    path = scenario.path or "<task>"
    entry = controller_entry(scenario.controller.type, path)
    return from_table(entry.params, scenario.controller.params, path, "controller.")


def check_controller_spec(scenario: Scenario) -> None:
    """Raise ScenarioError unless the controller, its allocator and its parameters are valid."""
    path = scenario.path or "<task>"
    entry = controller_entry(scenario.controller.type, path)
    if entry.uses_allocator:
        check_allocator(scenario.controller.allocator, path)
    controller_params(scenario)


__all__ = [
    "CONTROLLERS",
    "ControlOutput",
    "Controller",
    "ControllerEntry",
    "check_controller_spec",
    "controller_entry",
    "controller_params",
    "register_controller",
]
