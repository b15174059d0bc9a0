"""Fixtures of the allocator tests."""

from __future__ import annotations

import pytest
from allocation_problems import heavy_task_problems

from coop_qp.allocators import AllocationProblem


@pytest.fixture(scope="session")
def heavy_problems() -> list[AllocationProblem]:
    """The augmented-object controller's allocation problems on the heavy task, at states
    recorded during the move (0.3 s to 1.9 s)."""
    return heavy_task_problems()
