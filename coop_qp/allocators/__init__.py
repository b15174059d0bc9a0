"""Allocation strategies, one per file; :data:`ALLOCATORS` maps names to classes."""

from __future__ import annotations

from collections.abc import Callable

from coop_qp.allocators.allocator import Allocation, AllocationProblem, Allocator
from coop_qp.allocators.alpha import AlphaAllocator
from coop_qp.allocators.equal import EqualAllocator
from coop_qp.allocators.non_squeezing import NonSqueezingAllocator

ALLOCATORS: dict[str, Callable[[], Allocator]] = {
    AlphaAllocator.name: AlphaAllocator,
    EqualAllocator.name: EqualAllocator,
    NonSqueezingAllocator.name: NonSqueezingAllocator,
}


def register_allocator(name: str, factory: Callable[[], Allocator]) -> None:
    """Make an allocator selectable by name in task files and on the command line."""
    ALLOCATORS[name] = factory


__all__ = [
    "ALLOCATORS",
    "Allocation",
    "AllocationProblem",
    "Allocator",
    "AlphaAllocator",
    "EqualAllocator",
    "NonSqueezingAllocator",
    "register_allocator",
]
