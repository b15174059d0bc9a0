"""Small spatial-algebra helpers (world-aligned axes, twists ordered ``[v; omega]``)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pinocchio as pin

_I3 = np.eye(3)
_I3.setflags(write=False)


def skew(v: npt.ArrayLike) -> np.ndarray:
    """The 3x3 matrix ``[v x]`` such that ``skew(v) @ w == cross(v, w)`` (``pinocchio.skew``).

    Compiled kernels (``coop_qp/kernels``) write their own ``_skew``: numba cannot call
    Pinocchio.
    """
    return pin.skew(np.asarray(v, dtype=float))


def twist_shift(r: npt.ArrayLike) -> np.ndarray:
    """6x6 map from a twist at point A to the twist at point B = A + r (world axes).

    ``v_B = v_A + omega x r = v_A - [r x] omega``: the action matrix of the pure translation
    ``-r`` (``pin.SE3(I, -r).action``; Pinocchio orders twists ``[v; omega]`` too).
    """
    return pin.SE3(_I3, -np.asarray(r, dtype=float)).action


def wrench_shift(r: npt.ArrayLike) -> np.ndarray:
    """6x6 map from a wrench applied at point A to the same wrench at B = A - r.

    A force ``f`` at A has moment ``r x f`` about B: the dual action matrix of the pure
    translation ``r`` (``pin.SE3(I, r).dualAction``). ``wrench_shift(r) == twist_shift(r).T``.
    """
    return pin.SE3(_I3, np.asarray(r, dtype=float)).dualAction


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
