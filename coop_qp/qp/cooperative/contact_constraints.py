"""Friction-cone constraints of the cooperative QP: every pad's grasp wrench in its contact
wrench cone (:mod:`coop_qp.models.contact`), shrunk by a margin, with a minimum and a maximum
normal force.

For pad i with contact axes ``R_i`` (the hand frame), the grasp wrench ``F_i`` [N; N m]
(world axes, about the grasp point, applied to the object) must satisfy

    (H_i + m e_z^T) blockdiag(R_i^T, R_i^T) F_i <= 0          (16 rows, margin m)
    f_min <= n_i . f_i <= f_max                               (normal force [N])

``H_i`` are the normalized rows (f_z coefficient -1), so the first block reads
``a_k . w <= (1 - m) f_z``. Rows are divided by the object's weight ``m g``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from coop_qp.models.contact import ContactPad, normal_row, world_cone
from coop_qp.qp.builder import ProblemBuilder
from coop_qp.qp.problem import INF, Priority


@dataclass(frozen=True)
class ConeSettings:
    """How the QP keeps the pads in their cones.

    Attributes:
        min_force: smallest normal force of each pad [N] (> 0: the pad never lets go).
        max_force: largest normal force [N] (what the object can take without crushing).
        margin: fraction of the cone kept free, in [0, 1) [-].
    """

    min_force: float = 5.0
    max_force: float = 200.0
    margin: float = 0.2

    def __post_init__(self) -> None:
        if not 0.0 < self.min_force < self.max_force:
            raise ValueError(
                f"need 0 < min_force < max_force [N], got {self.min_force!r} and "
                f"{self.max_force!r}."
            )
        if not 0.0 <= self.margin < 1.0:
            raise ValueError(f"cone margin must be in [0, 1), got {self.margin!r}.")


def cone_rows(
    pads: Sequence[ContactPad | None],
    rotations: Sequence[np.ndarray],
    settings: ConeSettings,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows over the stacked grasp wrenches (6N,): ``lower <= C F <= upper``.

    Args:
        pads: per grasp, its pad or None (a weld: no rows).
        rotations: per grasp, the contact axes in the world (hand frame rotation).
        settings: margin and normal-force bounds.

    Returns:
        ``C`` (K, 6N), ``lower`` and ``upper`` (K,) in newtons (unscaled).
    """
    n = len(pads)
    rows, lo, hi = [], [], []
    for i, (pad, R) in enumerate(zip(pads, rotations, strict=True)):
        if pad is None:
            continue
        H = pad.cone().copy()
        H[:, 2] += settings.margin  # a_k . w - (1 - m) f_z <= 0
        block = np.zeros((H.shape[0] + 1, 6 * n))
        block[:-1, 6 * i : 6 * i + 6] = world_cone(H, R)
        block[-1, 6 * i : 6 * i + 6] = normal_row(R)
        rows.append(block)
        lo.append(np.r_[np.full(H.shape[0], -INF), settings.min_force])
        hi.append(np.r_[np.zeros(H.shape[0]), settings.max_force])
    if not rows:
        return np.zeros((0, 6 * n)), np.zeros(0), np.zeros(0)
    return np.vstack(rows), np.concatenate(lo), np.concatenate(hi)


def add_friction_cones(
    b: ProblemBuilder,
    wrench_map: np.ndarray,
    offset: np.ndarray,
    pads: Sequence[ContactPad | None],
    rotations: Sequence[np.ndarray],
    settings: ConeSettings,
    scale: float,
) -> None:
    """Add the cone rows on grasp wrenches ``F = wrench_map x + offset`` (6N,) of the
    variables ``x`` (priority ``FRICTION_CONE``); rows divided by ``scale`` [N]."""
    C, lo, hi = cone_rows(pads, rotations, settings)
    if C.shape[0] == 0:
        return
    M = C @ wrench_map / scale
    c = C @ offset / scale
    b.add_inequality("friction_cones", M, lo / scale - c, hi / scale - c, Priority.FRICTION_CONE)


def add_pad_centring(
    b: ProblemBuilder,
    wrench_map: np.ndarray,
    offset: np.ndarray,
    pads: Sequence[ContactPad | None],
    rotations: Sequence[np.ndarray],
    weight: float,
    scale: float,
) -> None:
    """Cost ``w sum_i |(tau_x / Y, tau_y / X, tau_z / (mu_c (X + Y))) / scale|^2`` on each
    pad's moment in contact axes, with ``F = wrench_map x + offset``: keeps the centre of
    pressure near the pad centre and the yaw moment small.

    Without it the effort term drives the pads' moments to the margin's boundary (they
    lower the joint torques), and a stiff pad then rests on one edge: MuJoCo measured the
    centre of pressure at the edge (margin 0) for a plan at 80 % of the way there.
    """
    if weight <= 0:
        return
    rows = []
    for i, (pad, R) in enumerate(zip(pads, rotations, strict=True)):
        if pad is None:
            continue
        lengths = np.array(
            [pad.half_y, pad.half_x, pad.pyramid_friction * (pad.half_x + pad.half_y)]
        )
        M = np.zeros((3, wrench_map.shape[0]))
        M[:, 6 * i + 3 : 6 * i + 6] = (R.T / lengths[:, None]) / scale
        rows.append(M)
    if not rows:
        return
    C = np.vstack(rows)
    b.add_least_squares_full(C @ wrench_map, -C @ offset, weight)
