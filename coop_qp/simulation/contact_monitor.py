"""What the pads do on the object during a run: slip, margin to the cone, normal force,
contact points, and whether the grasp is lost (the runner records it every tick)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from coop_qp.models.contact import cone_margin
from coop_qp.simulation.mujoco_scene import Scene

MAX_POINTS = 8  # contact points kept per pad and tick (box-box returns up to 8)


@dataclass(frozen=True)
class SlidingCheck:
    """When a pad slides: contact points of the pad on MuJoCo's friction limit on every tick
    of ``window`` [s] while the pad moves on the object faster than ``rate_max`` [m/s] or
    ``rate_rot_max`` [rad/s] over that window.

    A contact point is on its limit when it uses at least ``usage_min`` of MuJoCo's own
    elliptic cone (:attr:`coop_qp.simulation.contacts.PadContacts.cone_usage`); only such a
    point can slide. A pad that turns about one stuck corner has its other corners on the
    limit. Even with no point on its limit a pad creeps while the load changes (MuJoCo's
    friction is a soft velocity constraint: up to 0.02 mm/s and 0.05 mrad/s on the shipped
    pad tasks during their motion, kept after it); the rates are twice that. A pad at rest on
    its limit (held by the no-slip pass) is not sliding; one that creeps at 0.2 mrad/s has
    lost its grasp, only slowly, whatever its total slip.
    """

    window: float = 0.5  # [s]
    rate_max: float = 5e-5  # [m/s] 25 um over the window
    rate_rot_max: float = 1e-4  # [rad/s] 50 urad over the window
    usage_min: float = 0.99  # [-]


class ContactMonitor:
    """Per tick, what the pads do on the object: slip, margin to the cone, normal force,
    contact points; and whether the grasp is lost.

    Slip is the pad's displacement on the object since the start (after settling): the
    pad geom's placement in the object frame against the initial one, translation [m] and
    rotation angle [rad]. The margin is :func:`coop_qp.models.contact.cone_margin` of the
    measured pad wrench against the cone the controllers use (corner pyramids with
    ``mu / sqrt(2)``, inscribed in MuJoCo's circular cones): negative means outside that
    cone, not necessarily sliding. The true margin is the one of MuJoCo's contact itself:
    ``1 - max cone_usage`` over the pad's contact points (elliptic cone of radius ``mu`` per
    point; 0: some point on its limit). Sliding is judged by :class:`SlidingCheck`.

    Every figure of tick ``k`` is taken at one instant, the state that tick's step started
    from: the pad and the object from the same kinematics, the contact forces of that step.

    Args:
        scene: the scene (:class:`coop_qp.simulation.mujoco_scene.Scene`) with pads.
        ticks: how many ticks to record.
        sliding: when a pad on its friction limit counts as sliding.
    """

    def __init__(self, scene: Scene, ticks: int, sliding: SlidingCheck | None = None) -> None:
        self.scene = scene
        self.sliding = sliding or SlidingCheck()
        self.window = max(1, int(round(self.sliding.window / scene.model.opt.timestep)))
        self.arms = [i for i, p in enumerate(scene.pads) if p is not None]
        n = len(scene.pads)
        self.cones = {i: scene.pads[i].cone() for i in self.arms}  # type: ignore[union-attr]
        self.initial = {i: self._pad_in_object(i) for i in self.arms}
        nan = np.nan
        self.slip_m = np.full((ticks, n), nan)
        self.slip_rad = np.full((ticks, n), nan)
        self.margin = np.full((ticks, n), nan)
        self.margin_true = np.full((ticks, n), nan)
        self.at_limit = np.zeros((ticks, n), dtype=bool)
        self.limit_run = np.zeros(n, dtype=np.int64)  # ticks on the limit in a row, to k
        self.pad_in_object = np.full((ticks, n, 4, 4), nan)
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

    def _object_placement(self) -> pin.SE3:
        """The object frame in the world from the same kinematics as the pad geoms.

        After ``mj_step``, ``xpos``/``geom_xpos`` are those of the state the step started
        from (the contacts and their forces too), while ``qpos`` is already the next state:
        the object pose must come from ``xpos``/``xmat``, not from ``qpos``, or the slip
        compares the pad before a step with the object after it.
        """
        d = self.scene.data
        b = self.scene.object_body
        return pin.SE3(d.xmat[b].reshape(3, 3).copy(), d.xpos[b].copy())

    def _pad_in_object(self, i: int) -> pin.SE3:
        return self._object_placement().actInv(self._pad_placement(i))

    def record(self, k: int, wrenches: np.ndarray) -> None:
        """Tick ``k``'s read-out; ``wrenches`` (N, 6) the measured grasp wrenches (world
        axes, about the grasp points)."""
        for i in self.arms:
            contacts = self.scene.pad_contacts(i)
            placement = self._pad_placement(i)
            R = placement.rotation
            here = self._pad_in_object(i)
            self.pad_in_object[k, i] = here.homogeneous
            move = self.initial[i].actInv(here)
            self.slip_m[k, i] = float(np.linalg.norm(move.translation))
            self.slip_rad[k, i] = float(np.linalg.norm(pin.log3(move.rotation)))
            w_c = np.concatenate([R.T @ wrenches[i, :3], R.T @ wrenches[i, 3:]])
            self.margin[k, i] = float(cone_margin(self.cones[i], w_c))
            self.normal_force[k, i] = w_c[2]
            self.penetration[k, i] = contacts.penetration
            self.frame[k, i] = placement.homogeneous
            usage = contacts.cone_usage
            if usage.size:
                self.margin_true[k, i] = 1.0 - float(np.max(usage))
                self.at_limit[k, i] = bool(np.max(usage) >= self.sliding.usage_min)
            self.limit_run[i] = self.limit_run[i] + 1 if self.at_limit[k, i] else 0
            m = min(len(contacts.points), MAX_POINTS)
            self.points[k, i, :m, :3] = contacts.points[:m]
            self.points[k, i, :m, 3:] = contacts.forces[:m]

    def lost(self, k: int, max_slip: float, max_slip_rot: float) -> str | None:
        """Why the grasp is lost at tick ``k`` (a pad slid beyond the thresholds [m], [rad],
        or slides on its friction limit, :class:`SlidingCheck`), or None."""
        for i in self.arms:
            if self.slip_m[k, i] > max_slip or self.slip_rad[k, i] > max_slip_rot:
                return (
                    f"pad {i} ({self.scene.arms[i].name}) slid {self.slip_m[k, i] * 1e3:.1f} mm "
                    f"/ {self.slip_rad[k, i]:.3f} rad on the object (limits "
                    f"{max_slip * 1e3:.0f} mm / {max_slip_rot:.2f} rad)"
                )
            sliding = self.slide_rate(k, i)
            if sliding is not None:
                rate, rate_rot = sliding
                return (
                    f"pad {i} ({self.scene.arms[i].name}) slides on the object at "
                    f"{rate * 1e3:.3g} mm/s / {rate_rot * 1e3:.3g} mrad/s, contact points on "
                    f"their friction limit for the last {self.sliding.window:g} s (slip so far "
                    f"{self.slip_m[k, i] * 1e3:.3g} mm / {self.slip_rad[k, i] * 1e3:.3g} mrad)"
                )
        return None

    def slide_rate(self, k: int, i: int) -> tuple[float, float] | None:
        """Pad ``i``'s slip rate over the window ending at tick ``k`` ([m/s], [rad/s]) if it
        slides there (:class:`SlidingCheck`), else None."""
        w = self.window
        if k < w or self.limit_run[i] <= w:
            return None
        before, now = self.pad_in_object[k - w, i], self.pad_in_object[k, i]
        move = np.linalg.solve(before, now)
        span = w * float(self.scene.model.opt.timestep)
        rate = float(np.linalg.norm(move[:3, 3])) / span
        rate_rot = float(np.linalg.norm(pin.log3(move[:3, :3]))) / span
        if rate > self.sliding.rate_max or rate_rot > self.sliding.rate_rot_max:
            return rate, rate_rot
        return None

    def arrays(self, done: int) -> dict[str, np.ndarray]:
        """The recorded series, first ``done`` ticks, as ``RunLog.extra`` entries."""
        return {
            "contact_slip_m": self.slip_m[:done],
            "contact_slip_rad": self.slip_rad[:done],
            "contact_margin": self.margin[:done],
            "contact_margin_true": self.margin_true[:done],
            "contact_at_limit": self.at_limit[:done].astype(float),
            "contact_pad_in_object": self.pad_in_object[:done],
            "contact_slip_reference": np.repeat(self._reference_array()[None], done, axis=0),
            "contact_normal_force": self.normal_force[:done],
            "contact_penetration": self.penetration[:done],
            "contact_frame": self.frame[:done],
            "contact_points": self.points[:done],
            "contact_pyramid_friction": np.tile(self.pyramid_friction, (done, 1)),
        }

    def _reference_array(self) -> np.ndarray:
        """(N, 4, 4) each pad's placement in the object at the slip's reference (NaN: weld)."""
        out = np.full((len(self.scene.pads), 4, 4), np.nan)
        for i, placement in self.initial.items():
            out[i] = placement.homogeneous
        return out

    @property
    def pyramid_friction(self) -> np.ndarray:
        """(N,) the controllers' pyramid coefficient ``mu / sqrt 2`` per pad (NaN: a weld)."""
        return np.array([np.nan if p is None else p.pyramid_friction for p in self.scene.pads])

    def views(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Tick ``k``'s pad frames, normal forces, margins and points (for a viewer)."""
        return self.frame[k], self.normal_force[k], self.margin[k], self.points[k]
