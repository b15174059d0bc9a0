"""The team: arms, the object as the controller believes it, and the grasps.

Stacked dimensions and named slices live here, so callers never do index arithmetic.
A controller sees the team's state as joint arrays; the object's pose and twist are
obtained from arm 0's kinematics and its grasp (rigid-grasp assumption), not from the
simulator.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from coop_qp.arms.operational import EffectorTerms, effector_terms, shift_to_point
from coop_qp.arms.robot import ArmTerms, Robot
from coop_qp.models.contact import ContactPad
from coop_qp.models.rigid_object import RigidObject
from coop_qp.spatial import cross


@dataclass(frozen=True)
class TeamState:
    """Joint positions [rad] and velocities [rad/s] of every arm, plus optional wrist
    force sensing: ``grasp_wrenches`` (N, 6) [N; N m], the wrench each hand applies to the
    object, world axes, about the grasp point."""

    q: tuple[np.ndarray, ...]
    qd: tuple[np.ndarray, ...]
    grasp_wrenches: np.ndarray | None = None


@dataclass(frozen=True)
class ObjectState:
    """Object frame placement, twist ``[v of the frame origin; omega]`` [m/s; rad/s], world."""

    pose: pin.SE3
    twist: np.ndarray


class Team:
    """Arms rigidly holding one object.

    Args:
        arms: the arms at their base poses.
        obj: the object as the controller believes it (mass, centre of mass, inertia).
        grasps: per arm, the hand frame placement in the object frame.
        pads: per arm, the friction pad of a contact grasp (hand frame = contact frame),
            or None for a rigid (weld) grasp; default: every grasp rigid.
    """

    def __init__(
        self,
        arms: Sequence[Robot],
        obj: RigidObject,
        grasps: Sequence[pin.SE3],
        pads: Sequence[ContactPad | None] | None = None,
    ) -> None:
        if len(arms) < 2:
            raise ValueError(f"a team needs at least two arms, got {len(arms)}.")
        if len(grasps) != len(arms):
            raise ValueError(f"need one grasp per arm, got {len(grasps)} for {len(arms)} arms.")
        names = [a.name for a in arms]
        if len(set(names)) != len(names):
            raise ValueError(f"arm names must be unique, got {names}.")
        pads = list(pads) if pads is not None else [None] * len(arms)
        if len(pads) != len(arms):
            raise ValueError(f"need one pad (or None) per arm, got {len(pads)} for {len(arms)}.")
        self.arms = list(arms)
        self.object = obj
        self.grasps = [g.copy() for g in grasps]
        self.pads: tuple[ContactPad | None, ...] = tuple(pads)
        self._grasp_inv = [g.inverse() for g in self.grasps]

    @property
    def n_arms(self) -> int:
        return len(self.arms)

    @property
    def has_contacts(self) -> bool:
        """Whether any grasp is a friction pad."""
        return any(p is not None for p in self.pads)

    @property
    def dofs(self) -> list[int]:
        """Joints per arm."""
        return [a.nv for a in self.arms]

    @property
    def names(self) -> list[str]:
        return [a.name for a in self.arms]

    def check(self, state: TeamState) -> None:
        """Raise ValueError unless ``state`` matches the team's arms."""
        if len(state.q) != self.n_arms or len(state.qd) != self.n_arms:
            raise ValueError(f"state must hold {self.n_arms} arms.")
        for a, q, qd in zip(self.arms, state.q, state.qd, strict=True):
            a.check_state(q, qd)

    # -- kinematics ---------------------------------------------------------------------------

    def hand_target(self, i: int, object_pose: pin.SE3) -> pin.SE3:
        """Where arm i's hand must be for the object to be at ``object_pose``."""
        return object_pose * self.grasps[i]

    def object_state(self, hand: ArmTerms, i: int = 0) -> ObjectState:
        """Object pose and twist from arm i's hand terms (rigid grasp)."""
        pose = hand.pose * self._grasp_inv[i]
        r = pose.translation - hand.pose.translation
        twist = hand.twist.copy()
        twist[:3] += cross(hand.twist[3:], r)
        return ObjectState(pose=pose, twist=twist)

    def point_in_hand(self, i: int, point: npt.ArrayLike) -> np.ndarray:
        """An object-frame point [m] expressed in arm i's hand frame."""
        return self._grasp_inv[i].act(np.asarray(point, dtype=float))

    def hand_terms(self, state: TeamState) -> list[ArmTerms]:
        """Every arm's dynamics and hand-frame kinematics."""
        return [a.terms(q, qd) for a, q, qd in zip(self.arms, state.q, state.qd, strict=True)]

    def effectors_at(self, hands: Sequence[ArmTerms], point: npt.ArrayLike) -> list[EffectorTerms]:
        """Every arm's operational terms at an object-frame point (seen as a point of the hand)."""
        out = []
        for i, (robot, h) in enumerate(zip(self.arms, hands, strict=True)):
            r = h.pose.rotation @ self.point_in_hand(i, point)
            out.append(effector_terms(shift_to_point(h, r), robot.name))
        return out

    def grasp_points(self, hands: Sequence[ArmTerms]) -> np.ndarray:
        """(N, 3) hand frame origins [m], world."""
        return np.array([h.pose.translation for h in hands])
