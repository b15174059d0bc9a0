"""From the torque a controller commands to the torque at the joint: the torque loop.

Model, per joint ``j`` of limit ``tau_max,j`` [N m], every simulation step (``dt``):

* a first-order lag of bandwidth ``f`` [Hz] (time constant ``T = 1 / (2 pi f)``), exact for a
  command held over the step: ``y_k = y_k-1 + (1 - exp(-dt / T)) (u_k - y_k-1)``; the torque
  applied during step ``k`` is ``y_k``, the lag's output at its end (``f = 0``: ``y_k = u_k``).
  The loop starts at rest on its first command;
* a position-dependent ripple, as harmonic drives show:
  ``r tau_max,j sin(n q_j + phi_j)`` [N m], ``r`` = ``torque_ripple``, ``n`` =
  ``torque_ripple_cycles`` periods per joint revolution (a harmonic drive's ripple comes
  twice per turn of its wave generator: twice its gear ratio, about 200 on a 100:1 drive) and
  a phase ``phi_j`` uniform in ``[0, 2 pi)`` from the ``torque_ripple`` stream;
* white Gaussian noise of std ``torque_noise tau_max,j`` (``torque_noise`` stream);
* saturation at the limits, by MuJoCo's actuators, as in the ideal run.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from coop_qp.scenario.perturbations import Perturbations


class TorqueLoop:
    """The joint torque loops of the team (module docstring).

    Args:
        params: ``torque_bandwidth_hz``, ``torque_noise``, ``torque_ripple``,
            ``torque_ripple_cycles``.
        dt: the simulation step [s].
        limits: per arm, the joints' torque limits (n_i,) [N m].
        noise_rng: the ``torque_noise`` stream.
        ripple_rng: the ``torque_ripple`` stream (the phases, drawn here).
    """

    def __init__(
        self,
        params: Perturbations,
        dt: float,
        limits: Sequence[np.ndarray],
        noise_rng: np.random.Generator,
        ripple_rng: np.random.Generator,
    ) -> None:
        self.limit = np.concatenate([np.asarray(x, dtype=float) for x in limits])
        self.splits = np.cumsum([len(x) for x in limits])[:-1]
        ends = np.cumsum([len(x) for x in limits])
        self._bounds = [(int(a), int(b)) for a, b in zip([0, *self.splits], ends, strict=True)]
        f = params.torque_bandwidth_hz
        self.time_constant = 1.0 / (2 * np.pi * f) if f > 0 else 0.0  # [s]
        self.gain = 1.0 - np.exp(-dt / self.time_constant) if f > 0 else 1.0
        self.noise = params.torque_noise
        self.ripple = params.torque_ripple
        self.cycles = params.torque_ripple_cycles
        self.phase = (
            ripple_rng.uniform(0.0, 2 * np.pi, self.limit.shape)
            if self.ripple > 0
            else np.zeros_like(self.limit)
        )
        self.noise_rng = noise_rng
        self._y: np.ndarray | None = None

    @property
    def active(self) -> bool:
        return bool(self.time_constant or self.noise or self.ripple)

    def ripple_torque(self, q: np.ndarray) -> np.ndarray:
        """(n,) the ripple at joint positions ``q`` (n,) [rad], all arms stacked [N m]."""
        return self.ripple * self.limit * np.sin(self.cycles * q + self.phase)

    def apply(
        self, command: Sequence[np.ndarray], q: Sequence[np.ndarray]
    ) -> tuple[np.ndarray, ...]:
        """The torques at the joints this step [N m] per arm, for the ``command`` held over
        it and the true joint positions ``q`` [rad] (call once per step)."""
        u = np.concatenate(command)
        if self._y is None:
            self._y = u.copy()
        else:
            self._y = self._y + self.gain * (u - self._y)
        tau = self._y.copy()
        if self.ripple > 0:
            tau += self.ripple_torque(np.concatenate(q))
        if self.noise > 0:
            tau += self.noise * self.limit * self.noise_rng.standard_normal(tau.shape)
        return tuple(tau[a:b] for a, b in self._bounds)  # np.split's views, cheaper
