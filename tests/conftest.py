"""Shared fixtures: assembled tasks, random states."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from coop_qp.scenario.assembly import Assembly, assemble  # noqa: E402
from coop_qp.scenario.task_file import load_scenario  # noqa: E402


@pytest.fixture(scope="session")
def panda_task() -> Assembly:
    return assemble(load_scenario("two_panda_box"))


@pytest.fixture(scope="session")
def three_arm_task() -> Assembly:
    return assemble(load_scenario("three_arm_box"))


@pytest.fixture(scope="session")
def ur5_task() -> Assembly:
    return assemble(load_scenario("two_ur5_box"))


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261213)
