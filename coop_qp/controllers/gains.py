"""Parameter groups that several controllers share, declared once.

Each controller's parameter dataclass inherits the groups it uses, so a gain has one name,
one unit, one default and one help text wherever it appears in a ``[controller]`` table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coop_qp.params import param


@dataclass(frozen=True)
class PassiveCompensation:
    """Compensation of the joint damping and dry friction the URDF declares."""

    friction_compensation: bool = param(
        True, help="cancel the URDF joint damping and dry friction (feed-forward)"
    )


@dataclass(frozen=True)
class ObjectTracking(PassiveCompensation):
    """PD gains on the object's SE(3) error, per unit of the object's (augmented) inertia."""

    kp: float = param(400.0, unit="1/s^2", positive=True, help="object position stiffness")
    kd: float = param(40.0, unit="1/s", positive=True, help="object position damping")
    kp_rot: float = param(400.0, unit="1/s^2", positive=True, help="object orientation stiffness")
    kd_rot: float = param(40.0, unit="1/s", positive=True, help="object orientation damping")
    operational_point: np.ndarray | None = param(
        None, unit="m", length=3, help="object-frame point controlled; default the centre of mass"
    )


@dataclass(frozen=True)
class NullSpacePosture:
    """Joint-space behaviour in the arms' null space (redundant arms)."""

    null_damping: float = param(
        2.0, unit="N m s/rad", nonnegative=True, help="joint damping in the null space"
    )
    posture_gain: float = param(
        20.0, unit="N m/rad", nonnegative=True, help="pull to the initial posture, null space"
    )
