"""The allocator interface: share the object wrench ``F_o`` among the arms.

Every allocator sees the same :class:`AllocationProblem` and returns the wrench each arm
must produce at the object operational point, ``sum F_oi = F_o`` (Khatib 1988, eq. 29).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from coop_qp.exceptions import AllocationError
from coop_qp.models.contact import ContactPad


@dataclass(frozen=True)
class AllocationProblem:
    """What an allocator knows at one tick (world-aligned axes, at the operational point).

    Attributes:
        F_o: (6,) object wrench to produce [N; N m] (augmented-object control, eq. 28).
        jacobians: per arm (6, n_i) Jacobian of the operational point on the arm.
        torque_limits: per arm (n_i,) [N m].
        own_wrenches: per arm (6,) the wrench arm i needs for its own effector dynamics,
            ``Lambda_i F* + mu_i + p_i``.
        load_wrench: (6,) the wrench the object alone needs, ``Lambda_l F* + mu_l + p_l``.
            ``F_o = load_wrench + sum own_wrenches``.
        grasp_points: (N, 3) hand frame origins [m].
        point: (3,) operational point [m], world.
        base_torques: per arm (n_i,) every torque the controller adds besides
            ``J_i^T F_oi`` (own gravity, null-space and passive terms) [N m]: arm i's
            torque is ``J_i^T F_oi + base_torques[i]``. Allocators that respect torque limits
            need it; alpha, as printed, ignores it.
        pads: per arm, the friction pad of a contact grasp or None (a weld); empty: all
            welds.
        grasp_rotations: per arm (3, 3), the hand frame's axes in the world (a pad's
            contact axes); empty when no grasp is a pad.
        dry_friction: an arm of the team has dry joint friction, whose torque at rest the
            model does not carry (it loads the grasps: the QP allocators keep a margin).
    """

    F_o: np.ndarray
    jacobians: tuple[np.ndarray, ...]
    torque_limits: tuple[np.ndarray, ...]
    own_wrenches: tuple[np.ndarray, ...]
    load_wrench: np.ndarray
    grasp_points: np.ndarray
    point: np.ndarray
    base_torques: tuple[np.ndarray, ...] = ()
    pads: tuple[ContactPad | None, ...] = ()
    grasp_rotations: tuple[np.ndarray, ...] = ()
    dry_friction: bool = False

    @property
    def n_arms(self) -> int:
        return len(self.jacobians)

    @property
    def has_contacts(self) -> bool:
        return any(p is not None for p in self.pads)


@dataclass(frozen=True)
class Allocation:
    """One tick's allocation.

    Attributes:
        wrenches: (N, 6) per-arm wrenches at the operational point [N; N m].
        alpha: (N,) the shares if the allocator uses scalar shares, else ``None``.
        info: diagnostics by name (e.g. QP iterations), logged per tick with the
            controller's; run reports are computed from them (:mod:`coop_qp.reports`).
    """

    wrenches: np.ndarray
    alpha: np.ndarray | None = None
    info: dict[str, float] = field(default_factory=dict)


class Allocator(ABC):
    """Strategy that distributes ``F_o`` among the arms.

    Attributes:
        name: the registry name.
        contact_squeeze: on friction grasps, whether the controller adds a squeeze in
            ``null(W)`` to this allocator's split (closed-form splits know no friction).
            False for a split that must stay free of internal force (``non_squeezing``) or
            that keeps the pads in their cones itself (``qp``).
    """

    name: str = "allocator"
    contact_squeeze: bool = True

    @abstractmethod
    def allocate(self, problem: AllocationProblem) -> Allocation:
        """Per-arm wrenches with ``sum = problem.F_o``."""


def checked_allocation(allocation: object, n_arms: int, name: str) -> Allocation:
    """``allocation`` if it is an :class:`Allocation` of ``n_arms`` wrenches (and shares).

    An allocator may be third-party code: what it returns is checked before the controller
    uses it, so a wrong answer ends the run ``controller_failed`` with this message instead
    of broadcasting silently or failing deep in the torque computation.

    Raises:
        AllocationError: not an Allocation, or wrenches not (n_arms, 6), or alpha not
            (n_arms,).
    """
    if not isinstance(allocation, Allocation):
        raise AllocationError(
            f"allocator {name!r} returned {type(allocation).__name__}, not an Allocation."
        )
    wrenches = np.asarray(allocation.wrenches)
    if wrenches.shape != (n_arms, 6) or wrenches.dtype.kind not in "fiu":
        raise AllocationError(
            f"allocator {name!r} returned wrenches of shape {wrenches.shape} ({wrenches.dtype}), "
            f"expected ({n_arms}, 6) numbers: one wrench per arm."
        )
    if allocation.alpha is not None and np.shape(allocation.alpha) != (n_arms,):
        raise AllocationError(
            f"allocator {name!r} returned shares alpha of shape {np.shape(allocation.alpha)}, "
            f"expected ({n_arms},)."
        )
    return allocation
