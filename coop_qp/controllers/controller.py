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


NO_COMPILED_PATH = "the controller has no compiled path"
"""The default :attr:`Controller.fast_path_refusal`: a controller that declares none."""


class Controller(ABC):
    """Computes joint torques for the whole team every tick.

    Attributes:
        name: the controller's name in task files and on the command line.
        fast_path: the name of the compiled path this controller runs (None: it runs its
            readable reference code only).
        fast_path_refusal: why it runs no compiled path, in plain words (None when
            ``fast_path`` is set).
        reference_ticks: ticks that the readable reference code computed because the
            compiled path declined or fell back on that tick (every tick when there is no
            compiled path), counted since construction; a run reports the ticks of its own.
    """

    name: str = "controller"
    fast_path: str | None = None
    fast_path_refusal: str | None = NO_COMPILED_PATH
    reference_ticks: int = 0

    def reset(self, state: TeamState) -> None:  # noqa: B027 - optional hook
        """Called once with the initial state before the first tick."""

    @abstractmethod
    def compute(self, t: float, state: TeamState) -> ControlOutput:
        """Torques at time ``t`` [s] for the measured ``state``."""
