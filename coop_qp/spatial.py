"""Small spatial-algebra helpers (world-aligned axes, twists ordered ``[v; omega]``)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pinocchio as pin


def skew(v: npt.ArrayLike) -> np.ndarray:
    """The 3x3 matrix ``[v x]`` such that ``skew(v) @ w == cross(v, w)``."""
    x, y, z = np.asarray(v, dtype=float)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def twist_shift(r: npt.ArrayLike) -> np.ndarray:
    """6x6 map from a twist at point A to the twist at point B = A + r (world axes).

    ``v_B = v_A + omega x r = v_A - [r x] omega``.
    """
    X = np.eye(6)
    X[:3, 3:] = -skew(r)
    return X


def wrench_shift(r: npt.ArrayLike) -> np.ndarray:
    """6x6 map from a wrench applied at point A to the same wrench at B = A - r.

    A force ``f`` at A has moment ``r x f`` about B. ``wrench_shift(r) == twist_shift(r).T``.
    """
    X = np.eye(6)
    X[3:, :3] = skew(r)
    return X


def se3(xyz: npt.ArrayLike, rpy: npt.ArrayLike) -> pin.SE3:
    """A placement from a translation [m] and roll-pitch-yaw angles [rad] (fixed X-Y-Z axes)."""
    return pin.SE3(pin.rpy.rpyToMatrix(np.asarray(rpy, dtype=float)), np.asarray(xyz, dtype=float))


def pose_error(desired: pin.SE3, actual: pin.SE3) -> np.ndarray:
    """Pose error ``[p_d - p; log3(R_d R^T)]`` [m, rad], world axes."""
    e = np.empty(6)
    e[:3] = desired.translation - actual.translation
    e[3:] = pin.log3(desired.rotation @ actual.rotation.T)
    return e


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of two 3-vectors (``np.cross`` costs ~10x more on 3-vectors)."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )
