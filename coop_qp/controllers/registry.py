"""The controller registry: names for task files and the command line.

Built in one place from plain imports, plus the ``coop_qp.controllers`` entry points of
installed distributions (:mod:`coop_qp.plugins`), each a :class:`ControllerEntry`. In Python,
construct a controller directly (``AugmentedObjectController(team, trajectory, AlphaAllocator())``).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from coop_qp.allocators.allocator import Allocator
from coop_qp.controllers.adaptive import AdaptiveController, AdaptiveParams
from coop_qp.controllers.augmented_object import AugmentedObjectController, AugmentedObjectParams
from coop_qp.controllers.controller import Controller
from coop_qp.controllers.qp import (
    MinimaxQPController,
    MinimaxQPParams,
    QPController,
    QPParams,
)
from coop_qp.exceptions import AllocatorNotUsedError, UnknownNameError
from coop_qp.models.team import Team
from coop_qp.models.trajectory import Trajectory
from coop_qp.plugins import load_entry_points

ENTRY_POINT_GROUP = "coop_qp.controllers"

Build = Callable[[Team, Trajectory, Allocator | None, Any], Controller]


@dataclass(frozen=True)
class ControllerEntry:
    """How to build one controller type.

    Attributes:
        name: what ``[controller] type`` and ``--controller`` say.
        params: the frozen parameter dataclass that reads the ``[controller]`` table
            (fields declared with :func:`coop_qp.params.param`).
        build: ``build(team, trajectory, allocator_or_None, params) -> Controller``.
        uses_allocator: whether the controller shares ``F_o`` through an allocator.
        max_arms: the most arms it handles (None: any number).
        summary: one line for ``--help``.
    """

    name: str
    params: type
    build: Build
    uses_allocator: bool = False
    max_arms: int | None = None
    summary: str = ""


def _augmented_object(
    team: Team, trajectory: Trajectory, allocator: Allocator | None, params: Any
) -> Controller:
    if allocator is None:
        raise ValueError("the augmented-object controller needs an allocator")
    return AugmentedObjectController(team, trajectory, allocator, params)


def _adaptive(team: Team, trajectory: Trajectory, _: Allocator | None, params: Any) -> Controller:
    return AdaptiveController(team, trajectory, params)


def _qp(team: Team, trajectory: Trajectory, _: Allocator | None, params: Any) -> Controller:
    return QPController(team, trajectory, params)


def _qp_minimax(team: Team, trajectory: Trajectory, _: Allocator | None, params: Any) -> Controller:
    return MinimaxQPController(team, trajectory, params)


BUILTIN_CONTROLLERS: tuple[ControllerEntry, ...] = (
    ControllerEntry(
        "augmented_object",
        AugmentedObjectParams,
        _augmented_object,
        uses_allocator=True,
        summary="Khatib's augmented object, operational-space control with an allocator",
    ),
    ControllerEntry(
        "adaptive",
        AdaptiveParams,
        _adaptive,
        max_arms=2,
        summary="Slotine-Li adaptive control of two arms and an unknown object, PI squeeze",
    ),
    ControllerEntry(
        "qp",
        QPParams,
        _qp,
        summary="whole-body QP: object tracking, effort and posture costs under torque limits",
    ),
    ControllerEntry(
        "qp_minimax",
        MinimaxQPParams,
        _qp_minimax,
        summary="whole-body QP minimizing the largest torque ratio |tau|/tau_limit",
    ),
)


def _check_plugin(name: str, obj: object) -> ControllerEntry:
    if not isinstance(obj, ControllerEntry):
        raise TypeError(f"points at {obj!r}; it must be a coop_qp ControllerEntry.")
    return obj if obj.name == name else ControllerEntry(**{**obj.__dict__, "name": name})


@functools.cache
def controller_registry() -> Mapping[str, ControllerEntry]:
    """Every selectable controller by name: the built-in ones, then the entry points."""
    out = {e.name: e for e in BUILTIN_CONTROLLERS}
    for name, entry in load_entry_points(ENTRY_POINT_GROUP, _check_plugin).items():
        out.setdefault(name, entry)  # a plugin cannot shadow a built-in name
    return out


def controller_entry(name: str) -> ControllerEntry:
    """The entry of ``name``; raises :class:`UnknownNameError` listing the known names."""
    registry = controller_registry()
    if name not in registry:
        raise UnknownNameError("controller", name, registry)
    return registry[name]


def check_allocator_use(controller: str, allocator: str | None) -> None:
    """Raise :class:`AllocatorNotUsedError` if ``allocator`` is named for a controller that
    shares no ``F_o`` (it would be silently ignored)."""
    if allocator is not None and not controller_entry(controller).uses_allocator:
        allocating = [e.name for e in controller_registry().values() if e.uses_allocator]
        raise AllocatorNotUsedError(controller, allocator, allocating)
