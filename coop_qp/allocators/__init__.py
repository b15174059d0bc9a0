"""Allocation strategies, one per file; :mod:`~coop_qp.allocators.registry` names them."""

from coop_qp.allocators.allocator import Allocation, AllocationProblem, Allocator
from coop_qp.allocators.alpha import AlphaAllocator
from coop_qp.allocators.equal import EqualAllocator
from coop_qp.allocators.non_squeezing import NonSqueezingAllocator
from coop_qp.allocators.qp import QPAllocator, QPAllocatorSettings

__all__ = [
    "Allocation",
    "AllocationProblem",
    "Allocator",
    "AlphaAllocator",
    "EqualAllocator",
    "NonSqueezingAllocator",
    "QPAllocator",
    "QPAllocatorSettings",
]
