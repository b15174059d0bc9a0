"""The allocator registry: names for task files and the command line.

Built in one place from plain imports, plus the ``coop_qp.allocators`` entry points of
installed distributions (:mod:`coop_qp.plugins`). In Python, construct an allocator directly
(``AlphaAllocator()``): the registry is only for names written in files and on the CLI.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from dataclasses import dataclass

from coop_qp.allocators.allocator import Allocator
from coop_qp.allocators.alpha import AlphaAllocator
from coop_qp.allocators.alpha_load import AlphaLoadAllocator
from coop_qp.allocators.equal import EqualAllocator
from coop_qp.allocators.min_torque import MinTorqueAllocator
from coop_qp.allocators.non_squeezing import NonSqueezingAllocator
from coop_qp.allocators.pinv import PinvAllocator
from coop_qp.allocators.qp import QPAllocator
from coop_qp.allocators.qp_minimax import QPMinimaxAllocator
from coop_qp.exceptions import UnknownNameError
from coop_qp.plugins import load_entry_points

ENTRY_POINT_GROUP = "coop_qp.allocators"


@dataclass(frozen=True)
class AllocatorEntry:
    """One selectable allocator: its name, how to make a fresh one per run, one line of help."""

    name: str
    factory: Callable[[], Allocator]
    summary: str


def _summary(cls: object) -> str:
    doc = (getattr(cls, "__doc__", None) or "").strip()
    return doc.splitlines()[0].rstrip(".") if doc else ""


BUILTIN_ALLOCATORS: tuple[type[Allocator], ...] = (
    AlphaAllocator,
    AlphaLoadAllocator,
    EqualAllocator,
    MinTorqueAllocator,
    NonSqueezingAllocator,
    PinvAllocator,
    QPAllocator,
    QPMinimaxAllocator,
)


def _check_plugin(name: str, obj: object) -> AllocatorEntry:
    if isinstance(obj, AllocatorEntry):
        return obj
    if isinstance(obj, type) and issubclass(obj, Allocator):
        return AllocatorEntry(name, obj, _summary(obj))
    raise TypeError(f"points at {obj!r}; it must be an Allocator subclass (or an AllocatorEntry).")


@functools.cache
def allocator_registry() -> Mapping[str, AllocatorEntry]:
    """Every selectable allocator by name: the built-in ones, then the entry points."""
    out = {cls.name: AllocatorEntry(cls.name, cls, _summary(cls)) for cls in BUILTIN_ALLOCATORS}
    for name, entry in load_entry_points(ENTRY_POINT_GROUP, _check_plugin).items():
        out.setdefault(name, entry)  # a plugin cannot shadow a built-in name
    return out


def allocator_entry(name: str) -> AllocatorEntry:
    """The entry of ``name``; raises :class:`UnknownNameError` listing the known names."""
    registry = allocator_registry()
    if name not in registry:
        raise UnknownNameError("allocator", name, registry)
    return registry[name]


def make_allocator(name: str) -> Allocator:
    """A fresh allocator of that name (allocators may keep per-run state)."""
    return allocator_entry(name).factory()
