"""What the pads do on the object during a run: slip, margin to the cone, normal force,
contact points, and whether the grasp is lost (the runner records it every tick)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from coop_qp.models.contact import cone_margin
from coop_qp.simulation.mujoco_scene import Scene

MAX_POINTS = 8  # contact points kept per pad and tick (box-box returns up to 8)


class ContactMonitor:
    """Per tick, what the pads do on the object: slip, margin to the cone, normal force,
    contact points; and whether the grasp is lost.

    Slip is the pad's displacement on the object since the start (after settling): the
    pad geom's placement in the object frame against the initial one, translation [m] and
    rotation angle [rad]. The margin is :func:`coop_qp.models.contact.cone_margin` of the
    measured pad wrench against the cone the controllers use (corner pyramids with
    ``mu / sqrt(2)``, inscribed in MuJoCo's circular cones): negative means outside that
    cone, not necessarily sliding (the slip says whether it slid).

    Args:
        scene: the scene (:class:`coop_qp.simulation.mujoco_scene.Scene`) with pads.
        ticks: how many ticks to record.
    """

    def __init__(self, scene: Scene, ticks: int) -> None:
        self.scene = scene
        self.arms = [i for i, p in enumerate(scene.pads) if p is not None]
        n = len(scene.pads)
        self.cones = {i: scene.pads[i].cone() for i in self.arms}  # type: ignore[union-attr]
        self.initial = {i: self._pad_in_object(i) for i in self.arms}
        nan = np.nan
        self.slip_m = np.full((ticks, n), nan)
        self.slip_rad = np.full((ticks, n), nan)
        self.margin = np.full((ticks, n), nan)
        self.normal_force = np.full((ticks, n), nan)
        self.penetration = np.full((ticks, n), nan)
        self.frame = np.full((ticks, n, 4, 4), nan)
        self.points = np.full((ticks, n, MAX_POINTS, 6), nan)

    def _pad_placement(self, i: int) -> pin.SE3:
        """The pad's contact frame in the world: its front face centre, the hand's axes."""
        d = self.scene.data
        g = self.scene.pad_geoms[i]
        R = d.geom_xmat[g].reshape(3, 3).copy()
        pad = self.scene.pads[i]
        assert pad is not None
        return pin.SE3(R, d.geom_xpos[g] + R[:, 2] * (0.5 * pad.thickness))

    def _pad_in_object(self, i: int) -> pin.SE3:
        return self.scene.object_pose().actInv(self._pad_placement(i))

    def record(self, k: int, wrenches: np.ndarray) -> None:
        """Tick ``k``'s read-out; ``wrenches`` (N, 6) the measured grasp wrenches (world
        axes, about the grasp points)."""
        for i in self.arms:
            contacts = self.scene.pad_contacts(i)
            placement = self._pad_placement(i)
            R = placement.rotation
            move = self.initial[i].actInv(self._pad_in_object(i))
            self.slip_m[k, i] = float(np.linalg.norm(move.translation))
            self.slip_rad[k, i] = float(np.linalg.norm(pin.log3(move.rotation)))
            w_c = np.concatenate([R.T @ wrenches[i, :3], R.T @ wrenches[i, 3:]])
            self.margin[k, i] = float(cone_margin(self.cones[i], w_c))
            self.normal_force[k, i] = w_c[2]
            self.penetration[k, i] = contacts.penetration
            self.frame[k, i] = placement.homogeneous
            m = min(len(contacts.points), MAX_POINTS)
            self.points[k, i, :m, :3] = contacts.points[:m]
            self.points[k, i, :m, 3:] = contacts.forces[:m]

    def lost(self, k: int, max_slip: float, max_slip_rot: float) -> str | None:
        """Why the grasp is lost at tick ``k`` (a pad slid beyond the thresholds [m], [rad]),
        or None."""
        for i in self.arms:
            if self.slip_m[k, i] > max_slip or self.slip_rad[k, i] > max_slip_rot:
                return (
                    f"pad {i} ({self.scene.arms[i].name}) slid {self.slip_m[k, i] * 1e3:.1f} mm "
                    f"/ {self.slip_rad[k, i]:.3f} rad on the object (limits "
                    f"{max_slip * 1e3:.0f} mm / {max_slip_rot:.2f} rad)"
                )
        return None

    def arrays(self, done: int) -> dict[str, np.ndarray]:
        """The recorded series, first ``done`` ticks, as ``RunLog.extra`` entries."""
        return {
            "contact_slip_m": self.slip_m[:done],
            "contact_slip_rad": self.slip_rad[:done],
            "contact_margin": self.margin[:done],
            "contact_normal_force": self.normal_force[:done],
            "contact_penetration": self.penetration[:done],
            "contact_frame": self.frame[:done],
            "contact_points": self.points[:done],
            "contact_pyramid_friction": np.tile(self.pyramid_friction, (done, 1)),
        }

    @property
    def pyramid_friction(self) -> np.ndarray:
        """(N,) the controllers' pyramid coefficient ``mu / sqrt 2`` per pad (NaN: a weld)."""
        return np.array([np.nan if p is None else p.pyramid_friction for p in self.scene.pads])

    def views(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Tick ``k``'s pad frames, normal forces, margins and points (for a viewer)."""
        return self.frame[k], self.normal_force[k], self.margin[k], self.points[k]
