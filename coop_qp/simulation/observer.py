"""What the runner calls while a run goes on: the observer protocol (the live viewer is one).

The runner times only the controller call; an observer's methods run outside it, so an
observer may take time (the live viewer paces the run to real time by sleeping here)
without changing the controller's timing measurements.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np
import pinocchio as pin

from coop_qp.arms.robot import Robot

if TYPE_CHECKING:
    from coop_qp.simulation.log import RunLog


@runtime_checkable
class RunObserver(Protocol):
    """Receives a run as it happens.

    ``on_start`` once before the first tick, ``on_tick`` after every control tick,
    ``on_end`` once at the end, also when the run fails.

    Optional: an observer with ``on_contacts(pyramid_friction, frames, normal_forces,
    margins, points)`` gets, before each ``on_tick`` of a run with friction pads, the pads'
    read-out (per arm: the pyramid's ``mu / sqrt 2`` or NaN, the contact frame (4, 4), the
    normal force [N], the cone margin, up to 8 contact points and forces (8, 6); see
    :class:`coop_qp.simulation.contact_monitor.ContactMonitor`).

    Optional: an observer with ``on_push(point, force)`` gets, before each ``on_tick`` of a
    run with ``[perturbations]`` pushes, the push on the object (point (3,) [m] world, NaN
    when none acts; force (3,) [N] world axes).
    """

    def on_start(
        self, arms: Sequence[Robot], object_size: np.ndarray, grasps: Sequence[pin.SE3]
    ) -> None:
        """The team: arms at their base poses, box edges (3,) [m], hands in the object frame."""
        ...

    def on_tick(
        self,
        t: float,
        q: Sequence[np.ndarray],
        object_pose: pin.SE3,
        grasp_wrenches: np.ndarray,
        internal_wrenches: np.ndarray,
        tau: Sequence[np.ndarray],
        tau_limit: Sequence[np.ndarray],
    ) -> None:
        """One tick.

        Args:
            t: simulated time [s].
            q: per arm, joint positions (n_i,) [rad].
            object_pose: measured object frame placement in the world.
            grasp_wrenches: (N, 6) wrench each hand applies to the object [N; N m], world
                axes, moments about the grasp point.
            internal_wrenches: (N, 6) the internal (squeezing) part of ``grasp_wrenches``.
            tau: per arm, commanded joint torques (n_i,) [N m].
            tau_limit: per arm, joint torque limits (n_i,) [N m].
        """
        ...

    def on_end(self, status: str) -> None:
        """The run is over: "ok" or what went wrong."""
        ...


class Progress(Protocol):
    """A progress display the runner advances once per tick (a ``tqdm`` bar is one)."""

    def update(self, n: float | None = 1) -> bool | None:
        """``n`` more ticks are done."""
        ...


def feed_log(observer: RunObserver, log: RunLog) -> None:
    """Play a saved run through an observer, tick by tick (e.g. into a live viewer)."""
    arms = log.robots()
    observer.on_start(arms, log.object_size, [pin.SE3(a.grasp) for a in log.arms])
    limits = [a.torque_limit for a in log.arms]
    for k in range(log.ticks):
        observer.on_tick(
            float(log.t[k]),
            [q[k] for q in log.q],
            pin.SE3(log.object_pose[k]),
            log.grasp_wrenches[k],
            log.internal_wrenches[k],
            [tau[k] for tau in log.tau],
            limits,
        )
    observer.on_end(log.status)
