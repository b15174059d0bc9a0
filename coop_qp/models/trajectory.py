"""Desired motions of the object frame.

A trajectory gives, at time t, the desired placement of the object frame, its twist
``[v; omega]`` (velocity of the frame origin, world axes) and classical acceleration
``[a; omega_dot]``. Rotations are applied in world axes: ``R(t) = Exp(theta(t)) R_0``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from coop_qp.kernels import JIT, jit
from coop_qp.kernels.linalg import cross, mv
from coop_qp.kernels.sines import MAX_SINES, min_jerk, sines_coords

_STEP = 1e-6  # [s] of the central difference that gives SumOfSines' omega_dot
_TWO, _THREE = 2.0, 3.0  # the profile's exponents, passed at run time (kernels/sines.py)


@dataclass(frozen=True)
class Reference:
    """Desired object frame motion at one instant (world axes)."""

    pose: pin.SE3
    twist: np.ndarray  # (6,) [m/s; rad/s]
    acceleration: np.ndarray  # (6,) [m/s^2; rad/s^2]


class Trajectory(ABC):
    """A desired motion of the object frame."""

    @abstractmethod
    def __call__(self, t: float) -> Reference:
        """The reference at time ``t`` [s]."""


def min_jerk_profile(s: float) -> tuple[float, float, float]:
    """``(x, dx/ds, d2x/ds2)`` of ``x = 10 s^3 - 15 s^4 + 6 s^5`` on [0, 1], clamped outside
    (:func:`coop_qp.kernels.sines.min_jerk`, plain Python; the compiled sines share it)."""
    return min_jerk(float(s), 2.0, 3.0)


class Hold(Trajectory):
    """Stay at ``pose``."""

    def __init__(self, pose: pin.SE3) -> None:
        self.pose = pose.copy()

    def __call__(self, t: float) -> Reference:
        return Reference(self.pose.copy(), np.zeros(6), np.zeros(6))


class MinimumJerk(Trajectory):
    """Minimum-jerk move by a displacement, then hold.

    Args:
        start_pose: object frame placement at rest before ``start``.
        translation: displacement of the frame origin [m], world axes.
        rotation: rotation vector [rad] applied in world axes (``R = Exp(s theta) R_0``).
        start: when the move starts [s].
        duration: how long it takes [s].
    """

    def __init__(
        self,
        start_pose: pin.SE3,
        translation: npt.ArrayLike,
        rotation: npt.ArrayLike,
        start: float,
        duration: float,
    ) -> None:
        if duration <= 0:
            raise ValueError(f"duration must be positive, got {duration} s.")
        self.start_pose = start_pose.copy()
        self.translation = np.asarray(translation, dtype=float)
        self.rotation = np.asarray(rotation, dtype=float)
        self.start = float(start)
        self.duration = float(duration)
        self._direction = np.concatenate([self.translation, self.rotation])

    def __call__(self, t: float) -> Reference:
        x, dx, ddx = min_jerk_profile((t - self.start) / self.duration)
        T = self.duration
        R = pin.exp3(x * self.rotation) @ self.start_pose.rotation
        pose = pin.SE3(R, self.start_pose.translation + x * self.translation)
        return Reference(pose, self._direction * (dx / T), self._direction * (ddx / T**2))


class SumOfSines(Trajectory):
    """An exciting motion: each coordinate a sum of sines, faded in smoothly.

    ``p(t) = p_0 + w(t) sum_k a_k sin(2 pi f_k t)`` per axis, and the same for the rotation
    vector ``theta(t)`` with ``R = Exp(theta) R_0``; ``w`` is a minimum-jerk fade-in over
    ``ramp`` seconds so that the motion starts at rest. The angular velocity is
    ``omega = J_l(theta) theta_dot`` (left Jacobian of SO(3)); the angular acceleration is
    its central difference with a 1e-6 s step (error ~1e-10 rad/s^2).

    Args:
        start_pose: initial placement of the object frame.
        amplitudes: (6, K) amplitudes [m; rad] of K sines for x, y, z, theta_x, theta_y, theta_z.
        frequencies: (6, K) frequencies [Hz].
        ramp: fade-in time [s].
    """

    def __init__(
        self,
        start_pose: pin.SE3,
        amplitudes: npt.ArrayLike,
        frequencies: npt.ArrayLike,
        ramp: float = 1.0,
    ) -> None:
        self.start_pose = start_pose.copy()
        self.amplitudes = np.atleast_2d(np.asarray(amplitudes, dtype=float))
        self.frequencies = np.atleast_2d(np.asarray(frequencies, dtype=float))
        if self.amplitudes.shape != self.frequencies.shape or self.amplitudes.shape[0] != 6:
            raise ValueError(
                "amplitudes and frequencies must both be (6, K) arrays, got "
                f"{self.amplitudes.shape} and {self.frequencies.shape}."
            )
        self.ramp = float(ramp)
        self._products_: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def _coords(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        w = 2 * np.pi * self.frequencies
        s = (self.amplitudes * np.sin(w * t)).sum(axis=1)
        ds = (self.amplitudes * w * np.cos(w * t)).sum(axis=1)
        dds = -(self.amplitudes * w * w * np.sin(w * t)).sum(axis=1)
        if self.ramp > 0:
            x, dx, ddx = min_jerk_profile(t / self.ramp)
            dx, ddx = dx / self.ramp, ddx / self.ramp**2
            s, ds, dds = x * s, dx * s + x * ds, ddx * s + 2 * dx * ds + x * dds
        return s, ds, dds

    def _omega(self, t: float) -> np.ndarray:
        s, ds, _ = self._coords(t)
        return pin.Jexp3(-s[3:]) @ ds[3:]  # J_l(theta) = J_r(-theta)

    def _products(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(w, a w, a w^2)`` with ``w = 2 pi f``: the same products as :meth:`_coords`,
        formed once."""
        if self._products_ is None:
            w = 2 * np.pi * self.frequencies
            self._products_ = (w, self.amplitudes * w, self.amplitudes * w * w)
        return self._products_

    def _coords_at(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`_coords` at several times at once, (T, 6) each: the same elementwise
        operations and the same reductions (bit for bit, tested), one numpy call each, or
        all in one compiled call (:mod:`coop_qp.kernels.sines`, also bit for bit)."""
        w, aw, aww = self._products()
        if JIT and w.shape[1] <= MAX_SINES:
            out = np.empty((3, times.shape[0], 6))
            sines_coords(
                self.amplitudes, w, aw, aww, self.ramp, times, out[0], out[1], out[2], _TWO, _THREE
            )
            return out[0], out[1], out[2]
        wt = w[None] * times[:, None, None]
        sin, cos = np.sin(wt), np.cos(wt)
        s = (self.amplitudes * sin).sum(axis=2)
        ds = (aw * cos).sum(axis=2)
        dds = -(aww * sin).sum(axis=2)
        # After the fade-in (x = 1, dx = ddx = 0) the products below change nothing.
        if self.ramp > 0 and float(times.min()) < self.ramp:
            prof = np.array([min_jerk_profile(float(x) / self.ramp) for x in times])
            x, dx, ddx = prof[:, :1], prof[:, 1:2] / self.ramp, prof[:, 2:] / self.ramp**2
            s, ds, dds = x * s, dx * s + x * ds, ddx * s + 2 * dx * ds + x * dds
        return s, ds, dds

    def __call__(self, t: float) -> Reference:
        h = _STEP
        # t, t + h, t - h in one pass (omega_dot is omega's central difference).
        s3, ds3, dds3 = self._coords_at(np.array([t, t + h, t - h]))
        s, ds, dds = s3[0], ds3[0], dds3[0]
        R = pin.exp3(s[3:]) @ self.start_pose.rotation
        pose = pin.SE3(R, self.start_pose.translation + s[:3])
        omegas = [pin.Jexp3(-s3[k, 3:]) @ ds3[k, 3:] for k in range(3)]  # J_l = J_r(-theta)
        omega_dot = (omegas[1] - omegas[2]) / (2 * h)
        return Reference(
            pose, np.concatenate([ds[:3], omegas[0]]), np.concatenate([dds[:3], omega_dot])
        )


@jit
def point_motion(
    R: np.ndarray, t: np.ndarray, twist: np.ndarray, acceleration: np.ndarray, point: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position (3,) [m], twist (6,) and classical acceleration (6,) of the point ``point``
    (frame coordinates [m]) of a rigid frame at ``(R, t)`` with twist ``[v; omega]`` and
    classical acceleration ``[a; omega_dot]`` of its origin (world axes)."""
    rc = mv(R, point)
    w = twist[3:6]
    dw = acceleration[3:6]
    p = t + rc
    v = np.empty(6)
    v[0:3] = twist[0:3] + cross(w, rc)
    v[3:6] = w
    a = np.empty(6)
    a[0:3] = acceleration[0:3] + cross(dw, rc) + cross(w, cross(w, rc))
    a[3:6] = dw
    return p, v, a


def operational_reference(
    ref: Reference, point: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Desired position, twist and acceleration of an object-frame point from the frame's
    (:func:`point_motion`)."""
    return point_motion(
        np.ascontiguousarray(ref.pose.rotation),
        ref.pose.translation,
        np.asarray(ref.twist, dtype=float),
        np.asarray(ref.acceleration, dtype=float),
        np.asarray(point, dtype=float),
    )
