"""Allocation strategies, one per file; :mod:`~coop_qp.allocators.registry` names them."""

from coop_qp.allocators.allocator import Allocation, AllocationProblem, Allocator
from coop_qp.allocators.alpha import AlphaAllocator
from coop_qp.allocators.alpha_load import AlphaLoadAllocator
from coop_qp.allocators.equal import EqualAllocator
from coop_qp.allocators.min_torque import MinTorqueAllocator
from coop_qp.allocators.non_squeezing import NonSqueezingAllocator
from coop_qp.allocators.pinv import PinvAllocator
from coop_qp.allocators.qp import QPAllocator, QPAllocatorSettings
from coop_qp.allocators.qp_minimax import QPMinimaxAllocator, QPMinimaxAllocatorSettings

__all__ = [
    "Allocation",
    "AllocationProblem",
    "Allocator",
    "AlphaAllocator",
    "AlphaLoadAllocator",
    "EqualAllocator",
    "MinTorqueAllocator",
    "NonSqueezingAllocator",
    "PinvAllocator",
    "QPAllocator",
    "QPAllocatorSettings",
    "QPMinimaxAllocator",
    "QPMinimaxAllocatorSettings",
]
