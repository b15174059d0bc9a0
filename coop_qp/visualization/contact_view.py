"""Friction pads in the web view: each pad's friction pyramid, its contact points and their
forces, coloured by the pad's margin to its cone.

Per pad (world frame):

* the friction pyramid of the cone the controllers use (the corners' pyramids
  ``|f_x|, |f_y| <= mu_c f_z``, ``mu_c = mu / sqrt(2)``): apex at the pad centre, axis along
  the pad's inward normal, square section along the pad's edges, height ``f_n / k`` (the
  normal force at the force arrows' scale ``k`` [N/m]); a force inside it can be carried.
  Its colour is the margin (:func:`coop_qp.models.contact.cone_margin`): green from
  :data:`SAFE_MARGIN` up, through yellow, red at 0 and below;
* every contact point MuJoCo reports as a small dark sphere, with a thin arrow of its force.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from coop_qp.visualization import threejs as js
from coop_qp.visualization.arrows import ArrowShape, arrow_pose

SAFE_MARGIN = 0.2  # [-] margins from here up (the QP's default margin) are drawn green
MAX_POINTS = 8  # contact points drawn per pad
POINT_RADIUS = 0.006  # [m]
POINT_ARROW = ArrowShape(shaft_radius=0.003, head_radius=0.008, head_length=0.02)
_TINY = 1e-6
_GREEN = np.array([0.1, 0.75, 0.2])
_YELLOW = np.array([0.95, 0.8, 0.1])
_RED = np.array([0.9, 0.1, 0.1])


@dataclass(frozen=True)
class ContactView:
    """One pad at one instant.

    Attributes:
        placement: (4, 4) the pad's contact frame in the world (origin at its centre, z into
            the object).
        normal_force: the pad's push on the object [N].
        margin: margin of the pad's wrench to its cone [-] (1 pure push, 0 boundary).
        points: (K, 3) contact points [m], world.
        forces: (K, 3) force of each contact point on the object [N], world axes.
    """

    placement: np.ndarray
    normal_force: float
    margin: float
    points: np.ndarray
    forces: np.ndarray


def margin_colour(margin: float) -> np.ndarray:
    """(3,) RGB of a margin: red at 0 and below, yellow halfway, green from SAFE_MARGIN."""
    if not math.isfinite(margin):
        return _RED.copy()
    s = min(max(margin / SAFE_MARGIN, 0.0), 1.0)
    if s < 0.5:
        return _RED + (_YELLOW - _RED) * (2 * s)
    return _YELLOW + (_GREEN - _YELLOW) * (2 * s - 1)


def pyramid_object(pyramid_friction: float, key: str) -> js.Json:
    """A unit-height square pyramid of half-width ``mu_c`` at height 1, translucent."""
    radius = math.sqrt(2.0) * pyramid_friction  # circumradius of the square section
    geometry = js.cylinder(1.0, radius, 0.0, 4)
    # An overlay like the force arrows (no depth test): the pyramid points into the box.
    material = js.phong(0x1AA033, 0.45, depth_test=False, shininess=10.0)
    material["depthWrite"] = False
    return js.object_json("Mesh", geometry, material, key=key)


def pyramid_placement(
    placement: npt.ArrayLike, normal_force: float, newtons_per_metre: float
) -> np.ndarray:
    """(4, 4) placement of the unit pyramid: apex at the pad centre, ``f_n / k`` tall.

    The three.js cylinder is built along +y and centred: it is turned about its axis, lifted
    by half its height (apex at the origin), scaled, and its y axis mapped onto the pad's z.
    """
    height = max(float(normal_force), 0.0) / newtons_per_metre
    h = max(height, _TINY)
    local = np.eye(4)
    local[:3, :3] = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])  # y -> z, z -> -y
    # Turn the cylinder's 4-segment section (vertices on the axes) by 45 degrees about its
    # axis, so that the square's edges run along the pad's x and y.
    c = math.cos(math.pi / 4)
    turn = np.array([[c, 0, c, 0], [0, 1, 0, 0], [-c, 0, c, 0], [0, 0, 0, 1]])
    shift = np.eye(4)
    shift[1, 3] = 0.5
    scale = np.diag([h, h, h, 1.0])
    return np.asarray(placement, dtype=float) @ local @ scale @ shift @ turn


def point_placements(
    view: ContactView, newtons_per_metre: float
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """Per drawn point: (sphere, arrow group, shaft, head) placements; unused points shrink
    to nothing at the pad centre."""
    out = []
    centre = np.asarray(view.placement, dtype=float)[:3, 3]
    for k in range(MAX_POINTS):
        if k < len(view.points) and np.all(np.isfinite(view.points[k])):
            p, f = view.points[k], view.forces[k]
            sphere = np.eye(4)
            sphere[:3, 3] = p
        else:
            p, f = centre, np.zeros(3)
            sphere = np.diag([_TINY, _TINY, _TINY, 1.0])
            sphere[:3, 3] = p
        arrow = arrow_pose(p, f, newtons_per_metre, POINT_ARROW)
        out.append((sphere, arrow.group, arrow.shaft, arrow.head))
    return out


def views_from_arrays(
    frames: np.ndarray,
    normal_forces: np.ndarray,
    margins: np.ndarray,
    points: np.ndarray,
) -> tuple[ContactView | None, ...]:
    """One tick of the runner's ``contact_*`` series, per arm (None where there is no pad).

    Args:
        frames: (N, 4, 4); normal_forces, margins: (N,); points: (N, P, 6) positions and
            forces (NaN rows: no contact).
    """
    out: list[ContactView | None] = []
    for i in range(frames.shape[0]):
        if not np.all(np.isfinite(frames[i])):
            out.append(None)
            continue
        rows = points[i][np.all(np.isfinite(points[i]), axis=1)]
        out.append(
            ContactView(
                placement=frames[i].copy(),
                normal_force=float(normal_forces[i]),
                margin=float(margins[i]),
                points=rows[:, :3].copy(),
                forces=rows[:, 3:].copy(),
            )
        )
    return tuple(out)
