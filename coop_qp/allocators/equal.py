"""The baseline: every arm takes the same share, ``F_oi = F_o / N`` (the block
:func:`equal_split`)."""

from __future__ import annotations

import numpy as np

from coop_qp.allocators.allocator import (
    Allocation,
    AllocationProblem,
    Allocator,
    CompiledSplit,
    SplitInput,
    run_split,
)
from coop_qp.kernels import jit
from coop_qp.kernels.linalg import OK


@jit
def equal_split(
    problem: tuple, options: np.ndarray, wrenches: np.ndarray, alpha: np.ndarray
) -> int:
    """``alpha_i = 1/N``, ``F_oi = alpha_i F_o`` (:data:`~coop_qp.allocators.allocator.
    SplitBlock`)."""
    problem = SplitInput(*problem)
    N = alpha.shape[0]
    for i in range(N):
        alpha[i] = 1.0 / N
        wrenches[i] = alpha[i] * problem.F_o
    return OK


class EqualAllocator(Allocator):
    """``alpha_i = 1/N``."""

    name = "equal"

    def compiled_split(self) -> CompiledSplit:
        return CompiledSplit(equal_split, np.zeros(0), shares=True)

    def allocate(self, problem: AllocationProblem) -> Allocation:
        return run_split(self.compiled_split(), problem)[1]
