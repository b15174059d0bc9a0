"""When a command reaches the joints: control period, latency and jitter.

Model, in simulation steps ``k`` (``dt`` each):

* the controllers run at the steps ``k`` with ``k mod P = 0`` (``P = control_period_ticks``,
  at least 1), from the state measured at ``k``; between two runs their last command is held
  (zero-order hold);
* a command computed at step ``k`` arrives at the joints at step ``k + L + J_k``
  (``L = latency_ticks``; ``J_k`` uniform in ``0..jitter_ticks``, drawn from the ``jitter``
  stream): the torque applied at step ``n`` was computed from the state of step ``n - L`` or
  earlier;
* at each step the joints apply the newest command (by the step it was computed at) that has
  arrived; a command overtaken by a newer one is dropped. Before the first one arrives, the
  first is applied: the team rests in its initial state before ``t = 0``, so the commands of
  those earlier steps were that one.
"""

from __future__ import annotations

from typing import Generic, TypeVar

import numpy as np

from coop_qp.scenario.perturbations import Perturbations

C = TypeVar("C")


class CommandChannel(Generic[C]):
    """The path of the commands from the controllers to the joints (module docstring).

    Args:
        params: ``latency_ticks``, ``control_period_ticks``, ``jitter_ticks``.
        rng: the ``jitter`` stream.
    """

    def __init__(self, params: Perturbations, rng: np.random.Generator) -> None:
        self.latency = params.latency_ticks
        self.period = params.period
        self.jitter = params.jitter_ticks
        self.rng = rng
        self._queue: list[tuple[int, int, C]] = []  # (arrival step, sent step, command)
        self._current: tuple[int, C] | None = None  # (sent step, command) being applied
        self.delays: list[int] = []  # [steps] the delay of every command sent

    @property
    def active(self) -> bool:
        return bool(self.latency or self.period > 1 or self.jitter)

    def runs(self, k: int) -> bool:
        """Whether the controllers run at step ``k``."""
        return k % self.period == 0

    def send(self, k: int, command: C) -> None:
        """A command computed at step ``k``."""
        extra = int(self.rng.integers(0, self.jitter + 1)) if self.jitter else 0
        delay = self.latency + extra
        self.delays.append(delay)
        self._queue.append((k + delay, k, command))
        if self._current is None:
            self._current = (k, command)

    def receive(self, n: int) -> C:
        """The command the joints apply at step ``n``."""
        arrived = [item for item in self._queue if item[0] <= n]
        if arrived:
            newest = max(arrived, key=lambda item: item[1])
            if self._current is None or newest[1] >= self._current[0]:
                self._current = (newest[1], newest[2])
            self._queue = [item for item in self._queue if item[0] > n and item[1] > newest[1]]
        if self._current is None:
            raise RuntimeError("no command was sent before the first step")
        return self._current[1]
