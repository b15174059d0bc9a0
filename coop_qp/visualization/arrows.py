"""Force arrows: a shaft (cylinder) and a head (cone) whose tip is at ``origin + f / k``.

An arrow is three nodes: a group at the application point whose local y axis points along
the force (three.js cylinders and cones are built along y), a shaft and a head. Only the
lengths change with the force; the radii stay fixed so that small and large forces are
drawn alike. The tip is exactly at ``origin + f / k`` with ``k`` the scale [N/m]; arrows
shorter than the head shrink the head with them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from coop_qp.spatial import cross

_TINY = 1e-6  # [m] stands in for zero lengths, which would make the node matrix singular
_Y = np.array([0.0, 1.0, 0.0])


@dataclass(frozen=True)
class ArrowShape:
    """Dimensions of a force arrow [m]."""

    shaft_radius: float = 0.009
    head_radius: float = 0.022
    head_length: float = 0.05

    def __post_init__(self) -> None:
        for name in ("shaft_radius", "head_radius", "head_length"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"ArrowShape.{name} must be a positive length [m], got {value!r}.")


@dataclass(frozen=True)
class ArrowPose:
    """Node placements of one arrow.

    Attributes:
        group: (4, 4) world placement of the arrow: origin at the application point, local
            y along the force.
        shaft: (4, 4) placement of the unit-height shaft cylinder in the group, scaled along y.
        head: (4, 4) placement of the head cone in the group, scaled uniformly when short.
        length: arrow length [m], ``|f| / k``.
    """

    group: np.ndarray
    shaft: np.ndarray
    head: np.ndarray
    length: float


def rotation_onto(source: npt.ArrayLike, direction: npt.ArrayLike) -> np.ndarray:
    """The smallest rotation (3, 3) that takes the unit vector ``source`` onto ``direction``.

    A zero ``direction`` gives the identity; an opposite one a half turn about an axis
    normal to ``source``.
    """
    s = np.asarray(source, dtype=float)
    s = s / np.linalg.norm(s)
    d = np.asarray(direction, dtype=float)
    norm = np.linalg.norm(d)
    if norm < 1e-12:
        return np.eye(3)
    d = d / norm
    c = float(s @ d)
    if c < -1.0 + 1e-12:
        n = cross(s, np.array([1.0, 0.0, 0.0]))
        if np.linalg.norm(n) < 1e-6:
            n = cross(s, np.array([0.0, 1.0, 0.0]))
        n = n / np.linalg.norm(n)
        return 2.0 * np.outer(n, n) - np.eye(3)
    v = cross(s, d)
    vx = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def arrow_pose(
    origin: npt.ArrayLike, force: npt.ArrayLike, newtons_per_metre: float, shape: ArrowShape
) -> ArrowPose:
    """Placements of an arrow drawing ``force`` applied at ``origin``.

    Args:
        origin: (3,) application point [m], world.
        force: (3,) force [N], world axes.
        newtons_per_metre: drawing scale k [N/m]: the arrow is ``|f| / k`` long.
        shape: arrow radii and head length.
    """
    if not (math.isfinite(newtons_per_metre) and newtons_per_metre > 0):
        raise ValueError(f"newtons_per_metre must be positive [N/m], got {newtons_per_metre!r}.")
    f = np.asarray(force, dtype=float)
    length = float(np.linalg.norm(f)) / newtons_per_metre
    group = np.eye(4)
    group[:3, :3] = rotation_onto(_Y, f)
    group[:3, 3] = np.asarray(origin, dtype=float)
    head_length = min(shape.head_length, length)
    shaft_length = length - head_length
    shaft = np.diag([1.0, max(shaft_length, _TINY), 1.0, 1.0])
    shaft[1, 3] = 0.5 * shaft_length
    k = max(head_length / shape.head_length, _TINY)
    head = np.diag([k, k, k, 1.0])
    head[1, 3] = shaft_length + 0.5 * head_length
    return ArrowPose(group=group, shaft=shaft, head=head, length=length)


def nice_force_scale(max_force: float, max_length: float = 0.3) -> float:
    """The smallest 1-2-5 scale [N/m] that draws ``max_force`` [N] at most ``max_length`` [m] long.

    A zero (or non-finite) ``max_force`` gives 100 N/m.
    """
    if not (math.isfinite(max_force) and max_force > 0):
        return 100.0
    need = max_force / max_length
    exponent = math.floor(math.log10(need))
    for mantissa in (1.0, 2.0, 5.0, 10.0):
        scale = mantissa * 10.0**exponent
        if scale >= need * (1 - 1e-12):
            return scale
    return 10.0 ** (exponent + 1)  # pragma: no cover - the loop always returns
