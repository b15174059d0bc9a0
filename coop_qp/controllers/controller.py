"""The controller interface.

A controller sees the team's state as arrays and returns joint torques: it never reads
the simulator (and never imports MuJoCo or Meshcat).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from coop_qp.models.team import TeamState
from coop_qp.models.trajectory import Reference

if TYPE_CHECKING:  # a data container only: controllers never touch the simulator
    from coop_qp.simulation.log import RunLog


@dataclass(frozen=True)
class ControlOutput:
    """One tick's command.

    Attributes:
        torques: per arm (n_i,) joint torques [N m].
        reference: the desired object motion used this tick.
        info: diagnostics by name (floats or arrays), logged per tick, e.g. ``alpha``.
    """

    torques: tuple[np.ndarray, ...]
    reference: Reference
    info: dict[str, float | np.ndarray] = field(default_factory=dict)


class Controller(ABC):
    """Computes joint torques for the whole team every tick."""

    name: str = "controller"

    def reset(self, state: TeamState) -> None:  # noqa: B027 - optional hook
        """Called once with the initial state before the first tick."""

    @abstractmethod
    def compute(self, t: float, state: TeamState) -> ControlOutput:
        """Torques at time ``t`` [s] for the measured ``state``."""

    def summary(self, log: RunLog) -> dict[str, Any]:
        """Controller-specific figures for the run's metrics (e.g. final estimates), from
        the run's log (``log.extra`` holds every ``ControlOutput.info`` series)."""
        return {}
