"""Friction grasps: a flat rectangular pad pressed on a face of the object, and the
polyhedral cone of the wrenches it can transmit.

Contact frame: origin at the pad centre (the hand frame origin, on the object's face), z
along the inward normal (the hand's approach axis, into the object), x and y along the
pad's edges (the hand's x and y). A wrench ``w = [f; tau]`` [N; N m] in this frame, about
the pad centre, is the wrench the pad applies to the object.

The contact wrench cone (CWC) of a pad of half-lengths X, Y that touches at its four
corners with Coulomb friction ``mu`` (Caron, Pham and Nakamura, ICRA 2015) is, in halfspace
form, ``H w <= 0`` with 16 rows:

* friction ``|f_x| <= mu f_z``, ``|f_y| <= mu f_z``;
* centre of pressure inside the pad ``|tau_x| <= Y f_z``, ``|tau_y| <= X f_z``;
* yaw ``tau_min <= tau_z <= tau_max``,
  ``tau_min = -mu (X + Y) f_z + |Y f_x - mu tau_x| + |X f_y - mu tau_y|``,
  ``tau_max = +mu (X + Y) f_z - |Y f_x + mu tau_x| - |X f_y + mu tau_y|``.

In span form it is the conic hull of the 16 wrenches of the edges ``(+-mu, +-mu, 1)`` of the
point-contact pyramids at the corners ``(+-X, +-Y, 0)`` (:func:`span_generators`; tests check
both forms agree, by a linear program, on sampled wrenches).

The simulator's point contacts have circular (elliptic) Coulomb cones of radius ``mu``;
the controllers use the square pyramid inscribed in them, ``mu_c = mu / sqrt(2)``
(:attr:`ContactPad.pyramid_friction`), so a wrench the controller accepts is one MuJoCo can
transmit.

Rows are normalized so that each one reads ``a_k . w <= f_z`` (the f_z coefficient is -1).
The margin of a wrench (:func:`cone_margin`) is then ``1 - max_k (a_k . w) / f_z``: 1 for a
pure normal push, 0 on the boundary, negative outside; a cone shrunk by the margin ``m``
is ``a_k . w <= (1 - m) f_z``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

DEFAULT_PAD_SIZE = (0.06, 0.06)  # [m] a 6 x 6 cm rubber pad
DEFAULT_PAD_FRICTION = 0.8  # [-] rubber on cardboard / wood
DEFAULT_PAD_THICKNESS = 0.01  # [m]


@dataclass(frozen=True)
class ContactPad:
    """A flat rectangular friction pad fixed to a hand.

    Attributes:
        size: edge lengths along the hand's x and y axes [m].
        friction: Coulomb coefficient ``mu`` of pad on object [-] (each corner's cone is
            circular with this radius in the simulator).
        torsional: MuJoCo's torsional friction coefficient [m] of each contact point
            (``condim = 4``); 0 (default): point contacts without torsion (``condim = 3``),
            the four-corner model the cone describes exactly. The controllers' cone ignores
            it (conservative).
        thickness: pad thickness along the hand's z axis [m] (geometry only).
    """

    size: tuple[float, float] = DEFAULT_PAD_SIZE
    friction: float = DEFAULT_PAD_FRICTION
    torsional: float = 0.0
    thickness: float = DEFAULT_PAD_THICKNESS

    def __post_init__(self) -> None:
        if len(self.size) != 2 or not all(math.isfinite(s) and s > 0 for s in self.size):
            raise ValueError(f"pad size must be two positive edge lengths [m], got {self.size!r}.")
        if not (math.isfinite(self.friction) and self.friction > 0):
            raise ValueError(
                f"pad friction must be a positive coefficient, got {self.friction!r} "
                f"(rubber on cardboard is about 0.8)."
            )
        if not (math.isfinite(self.torsional) and self.torsional >= 0):
            raise ValueError(f"pad torsional friction must be >= 0 [m], got {self.torsional!r}.")
        if not (math.isfinite(self.thickness) and self.thickness > 0):
            raise ValueError(f"pad thickness must be positive [m], got {self.thickness!r}.")

    @property
    def half_x(self) -> float:
        """Half-length along the contact x axis [m]."""
        return 0.5 * float(self.size[0])

    @property
    def half_y(self) -> float:
        """Half-length along the contact y axis [m]."""
        return 0.5 * float(self.size[1])

    @property
    def pyramid_friction(self) -> float:
        """``mu / sqrt(2)``: the square pyramid inscribed in the circular cone [-]."""
        return self.friction / math.sqrt(2.0)

    def cone(self) -> np.ndarray:
        """(16, 6) normalized halfspace rows of the pad's cone with ``mu_c``
        (:func:`contact_wrench_cone`)."""
        return contact_wrench_cone(self.half_x, self.half_y, self.pyramid_friction)


def contact_wrench_cone(half_x: float, half_y: float, mu: float) -> np.ndarray:
    """The CWC of a rectangular pad in halfspace form (Caron et al. 2015, module docstring).

    Args:
        half_x, half_y: pad half-lengths X, Y [m].
        mu: friction coefficient of the corners' square pyramids [-].

    Returns:
        (16, 6) ``H`` with ``w`` in the cone iff ``H w <= 0``, ``w = [f; tau]`` [N; N m]
        about the pad centre in contact axes; every row has f_z coefficient -1.
    """
    X, Y = float(half_x), float(half_y)
    if not (X > 0 and Y > 0 and mu > 0):
        raise ValueError(f"need positive half-lengths and friction, got {X}, {Y}, {mu}.")
    rows = [
        [1.0 / mu, 0, -1, 0, 0, 0],
        [-1.0 / mu, 0, -1, 0, 0, 0],
        [0, 1.0 / mu, -1, 0, 0, 0],
        [0, -1.0 / mu, -1, 0, 0, 0],
        [0, 0, -1, 1.0 / Y, 0, 0],
        [0, 0, -1, -1.0 / Y, 0, 0],
        [0, 0, -1, 0, 1.0 / X, 0],
        [0, 0, -1, 0, -1.0 / X, 0],
    ]
    c = mu * (X + Y)
    for s1 in (1.0, -1.0):
        for s2 in (1.0, -1.0):
            # tau_z >= tau_min: s1 (Y f_x - mu tau_x) + s2 (X f_y - mu tau_y) - tau_z <= c f_z
            rows.append([s1 * Y / c, s2 * X / c, -1, -s1 * mu / c, -s2 * mu / c, -1.0 / c])
            # tau_z <= tau_max: s1 (Y f_x + mu tau_x) + s2 (X f_y + mu tau_y) + tau_z <= c f_z
            rows.append([s1 * Y / c, s2 * X / c, -1, s1 * mu / c, s2 * mu / c, 1.0 / c])
    return np.array(rows, dtype=float)


def span_generators(half_x: float, half_y: float, mu: float) -> np.ndarray:
    """(6, 16) the cone's span form: edge wrenches ``[e; p x e]`` of the corners' pyramids,
    edges ``e = (+-mu, +-mu, 1)`` at corners ``p = (+-X, +-Y, 0)`` (contact axes)."""
    out = []
    for px in (half_x, -half_x):
        for py in (half_y, -half_y):
            p = np.array([px, py, 0.0])
            for ex in (mu, -mu):
                for ey in (mu, -mu):
                    e = np.array([ex, ey, 1.0])
                    out.append(np.concatenate([e, np.cross(p, e)]))
    return np.array(out).T


def cone_margin(cone: np.ndarray, wrench: npt.ArrayLike) -> np.ndarray:
    """Margin of contact-frame wrenches to a normalized cone (module docstring).

    Args:
        cone: (K, 6) normalized rows (:func:`contact_wrench_cone`).
        wrench: (..., 6) wrenches [N; N m] about the pad centre, contact axes.

    Returns:
        (...,) ``1 - max_k (a_k . w) / f_z``: 1 for a pure push, 0 on the boundary, < 0
        outside; -1 where the pad does not push (``f_z <= 0``).
    """
    w = np.asarray(wrench, dtype=float)
    fz = w[..., 2]
    a = cone.copy()
    a[:, 2] = 0.0  # a_k . w without the f_z term
    worst = np.max(w @ a.T, axis=-1)
    safe = np.where(fz > 0, fz, 1.0)
    return np.where(fz > 0, 1.0 - worst / safe, -1.0)


def to_contact_frame(rotation: npt.ArrayLike, wrench: npt.ArrayLike) -> np.ndarray:
    """Wrenches (..., 6) in world axes -> contact axes, ``R`` (3, 3) the contact axes in
    the world (same reference point)."""
    R = np.asarray(rotation, dtype=float)
    w = np.asarray(wrench, dtype=float)
    return np.concatenate([w[..., :3] @ R, w[..., 3:] @ R], axis=-1)


def world_cone(cone: np.ndarray, rotation: npt.ArrayLike) -> np.ndarray:
    """Cone rows acting on world-axes wrenches: ``H blockdiag(R^T, R^T)`` (K, 6)."""
    R = np.asarray(rotation, dtype=float)
    return np.hstack([cone[:, :3] @ R.T, cone[:, 3:] @ R.T])


def normal_row(rotation: npt.ArrayLike) -> np.ndarray:
    """(6,) the row giving ``f_z`` (the normal push [N]) of a world-axes wrench."""
    R = np.asarray(rotation, dtype=float)
    return np.concatenate([R[:, 2], np.zeros(3)])


def default_squeeze(mass: float, pads: list[ContactPad], gravity: float = 9.81) -> float:
    """Normal force [N] each pad presses with so that friction alone carries the weight
    twice over: ``2 m g / (N mu_c)`` with the controller's pyramid ``mu_c``.

    With N pads pushing on vertical faces, friction can carry at most ``N mu_c f_n``; the
    factor 2 leaves room for the object's accelerations and moments.
    """
    if not pads:
        raise ValueError("default_squeeze needs at least one pad.")
    mu = min(p.pyramid_friction for p in pads)
    return 2.0 * mass * gravity / (len(pads) * mu)
