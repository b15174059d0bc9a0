"""The controller interface.

A controller sees the team's state as arrays and returns joint torques: it never reads
the simulator (and never imports MuJoCo or Meshcat).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from coop_qp.models.team import TeamState
from coop_qp.models.trajectory import Reference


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
