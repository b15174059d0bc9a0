"""What the controllers read: joint encoders and wrist force/torque sensors with their errors.

Joint model, every simulation step, per joint (``joint_sensing`` stream):

* position ``q_m = Q(q + s_q e)`` [rad]: white Gaussian noise of std ``s_q``, then the
  encoder's quantization ``Q(x) = r round(x / r)`` for a resolution ``r`` > 0;
* velocity, ``velocity_from = "measured"``: ``qd_m = qd + s_qd e`` [rad/s];
  ``"difference"``: ``v_k = (q_m,k - q_m,k-1) / dt``, then a first-order low-pass of cutoff
  ``f_c`` (``y_k = y_k-1 + a (v_k - y_k-1)``, ``a = 1 - exp(-2 pi f_c dt)``; ``f_c = 0``: the raw
  difference), as a real arm's drive estimates it. The first reading (the arm at rest before
  the run) has zero velocity.

Wrist sensors (``wrench_sensing`` stream): each grasp wrench the controllers read, (N, 6)
[N; N m], gets white Gaussian noise of std ``wrench_force_noise`` on the force and
``wrench_torque_noise`` on the moment, per axis.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from coop_qp.scenario.perturbations import Perturbations, VelocitySource


class JointSensor:
    """The encoders and velocity estimate of every joint of the team (module docstring).

    Args:
        params: the noise, resolution and velocity source.
        dt: the simulation step [s].
        sizes: the joints of each arm.
        rng: the ``joint_sensing`` stream.
    """

    def __init__(
        self, params: Perturbations, dt: float, sizes: Sequence[int], rng: np.random.Generator
    ) -> None:
        self.position_noise = params.joint_position_noise  # [rad]
        self.velocity_noise = params.joint_velocity_noise  # [rad/s]
        self.resolution = params.encoder_resolution  # [rad]
        self.difference = params.velocity_from is VelocitySource.DIFFERENCE
        f = params.velocity_filter_hz
        self.gain = 1.0 - np.exp(-2 * np.pi * f * dt) if f > 0 else 1.0
        self.dt = dt
        self.splits = np.cumsum(sizes)[:-1]
        ends = np.cumsum(sizes)
        self._bounds = [(int(a), int(b)) for a, b in zip([0, *self.splits], ends, strict=True)]
        self.rng = rng
        self._q_prev: np.ndarray | None = None
        self._v: np.ndarray | None = None

    @property
    def active(self) -> bool:
        return bool(
            self.position_noise or self.velocity_noise or self.resolution or self.difference
        )

    def read(
        self, q: Sequence[np.ndarray], qd: Sequence[np.ndarray]
    ) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
        """The measured positions [rad] and velocities [rad/s] per arm for the true ``q``,
        ``qd`` of this step (call once per step)."""
        q_all = np.concatenate(q)
        if self.position_noise > 0:
            q_all = q_all + self.position_noise * self.rng.standard_normal(q_all.shape)
        if self.resolution > 0:
            q_all = self.resolution * np.round(q_all / self.resolution)
        if self.difference:
            if self._q_prev is None:
                v = np.zeros_like(q_all)
                self._v = v
            else:
                assert self._v is not None
                raw = (q_all - self._q_prev) / self.dt
                v = self._v + self.gain * (raw - self._v)
                self._v = v
            self._q_prev = q_all
        else:
            v = np.concatenate(qd)
            if self.velocity_noise > 0:
                v = v + self.velocity_noise * self.rng.standard_normal(v.shape)
        # Views of each arm's columns (what np.split gives, without its cost every step).
        return tuple(q_all[a:b] for a, b in self._bounds), tuple(v[a:b] for a, b in self._bounds)


class WrenchSensor:
    """Wrist force/torque sensors with white noise (module docstring).

    Args:
        params: ``wrench_force_noise`` [N], ``wrench_torque_noise`` [N m].
        rng: the ``wrench_sensing`` stream.
    """

    def __init__(self, params: Perturbations, rng: np.random.Generator) -> None:
        self.std = np.array([params.wrench_force_noise] * 3 + [params.wrench_torque_noise] * 3)
        self.rng = rng
        self._active = bool(np.any(self.std > 0))

    @property
    def active(self) -> bool:
        return self._active

    def read(self, wrenches: np.ndarray | None) -> np.ndarray | None:
        """(N, 6) the measured grasp wrenches [N; N m], world axes, about the grasp points."""
        if wrenches is None or not self.active:
            return wrenches
        return wrenches + self.std * self.rng.standard_normal(wrenches.shape)
