"""The allocator interface: share the object wrench ``F_o`` among the arms.

Every allocator sees the same :class:`AllocationProblem` and returns the wrench each arm
must produce at the object operational point, ``sum F_oi = F_o`` (Khatib 1988, eq. 29).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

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

    def compiled_split(self) -> CompiledSplit | None:
        """The block that computes this allocator's split, or None (the default: the
        controllers' compiled ticks then call :meth:`allocate` between their blocks).

        An allocator that declares one must compute :meth:`allocate` with it (the closed-form
        allocators' ``allocate`` runs it through :func:`run_split`), so both are one formula;
        a subclass that overrides :meth:`allocate` without declaring its own split is run
        as it is (:func:`declared_split`)."""
        return None


class SplitInput(NamedTuple):
    """An :class:`AllocationProblem` as stacked arrays, what a compiled split reads (N arms,
    m the most joints of any arm; world-aligned axes, at the operational point).

    Attributes:
        F_o: (6,) object wrench [N; N m].
        load: (6,) the object's own wrench ``Lambda_l F* + mu_l + p_l``.
        own: (N, 6) each arm's own effector wrench.
        J: (N, 6, m) each arm's Jacobian of the operational point, zero-padded.
        dofs: (N,) int64 joints per arm.
        taubar: (N, m) torque limits [N m] (padding: 1).
        base: (N, m) base torques [N m] (padding: 0).
        points: (N, 3) grasp points [m].
        point: (3,) the operational point [m].
    """

    F_o: np.ndarray
    load: np.ndarray
    own: np.ndarray
    J: np.ndarray
    dofs: np.ndarray
    taubar: np.ndarray
    base: np.ndarray
    points: np.ndarray
    point: np.ndarray

    @classmethod
    def of(cls, problem: AllocationProblem) -> SplitInput:
        """The stacked arrays of ``problem``."""
        N = problem.n_arms
        dofs = np.array([J.shape[1] for J in problem.jacobians], dtype=np.int64)
        m = int(dofs.max())
        J = np.zeros((N, 6, m))
        taubar = np.ones((N, m))
        base = np.zeros((N, m))
        for i, n in enumerate(dofs):
            J[i, :, :n] = problem.jacobians[i]
            taubar[i, :n] = problem.torque_limits[i]
            if problem.base_torques:
                base[i, :n] = problem.base_torques[i]
        return cls(
            F_o=np.asarray(problem.F_o, dtype=float),
            load=np.asarray(problem.load_wrench, dtype=float),
            own=np.array(problem.own_wrenches, dtype=float).reshape(N, 6),
            J=J,
            dofs=dofs,
            taubar=taubar,
            base=base,
            points=np.ascontiguousarray(problem.grasp_points, dtype=float),
            point=np.asarray(problem.point, dtype=float),
        )


SplitBlock = Callable[[tuple, np.ndarray, np.ndarray, np.ndarray], int]
"""``split(problem, options, wrenches, alpha) -> status``: fills ``wrenches`` (N, 6) and, if
the split has shares, ``alpha`` (N,); returns :data:`~coop_qp.kernels.linalg.OK` or why not
(``EDGE_CASE``, ``SINGULAR``: then nothing is trusted and :meth:`Allocator.allocate` decides).
``problem`` is ``tuple(SplitInput)``, the fields as a plain tuple (numba types a plain tuple
of arrays several times faster than a NamedTuple when it is called from Python): a split
begins with ``problem = SplitInput(*problem)``."""


class CompiledSplit(NamedTuple):
    """What an allocator declares of its compiled split (:meth:`Allocator.compiled_split`).

    Attributes:
        split: the block (:data:`SplitBlock`), a function decorated with
            :func:`coop_qp.kernels.jit`.
        options: (k,) the allocator's options as numbers, read by the block.
        shares: the block fills scalar shares ``alpha`` (reported as the allocation's).
    """

    split: SplitBlock
    options: np.ndarray
    shares: bool = False


def declared_split(allocator: Allocator) -> tuple[CompiledSplit | None, str | None]:
    """``(split, None)`` where ``allocator`` declares a compiled split that computes its
    :meth:`~Allocator.allocate`, else ``(None, why)``: none declared, or a subclass
    overrides ``allocate`` but inherits the split (the split would not be its formula)."""
    cls = type(allocator)
    home_allocate = next(k for k in cls.__mro__ if "allocate" in vars(k))
    home_split = next(k for k in cls.__mro__ if "compiled_split" in vars(k))
    if home_split is Allocator:
        return None, f"allocator {allocator.name!r} ({cls.__name__}) declares no compiled split"
    if home_allocate is not home_split and issubclass(home_allocate, home_split):
        return None, (
            f"allocator {allocator.name!r} ({cls.__name__}) overrides allocate but not "
            f"compiled_split"
        )
    return allocator.compiled_split(), None


def run_split(split: CompiledSplit, problem: AllocationProblem) -> tuple[int, Allocation]:
    """``(status, allocation)`` of ``split`` on ``problem`` (the allocation is valid only for
    status ``OK``): the readable :meth:`Allocator.allocate` of a closed-form allocator."""
    N = problem.n_arms
    wrenches, alpha = np.zeros((N, 6)), np.zeros(N)
    status = int(split.split(tuple(SplitInput.of(problem)), split.options, wrenches, alpha))
    return status, Allocation(wrenches=wrenches, alpha=alpha if split.shares else None)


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
