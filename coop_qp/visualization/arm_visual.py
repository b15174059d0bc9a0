"""What the viewer draws of one arm: its links' collision shapes and a ring at each joint.

Each drawn link is a node placed at the link's world placement ``oMf`` (the base pose is
folded into :class:`~coop_qp.arms.robot.Robot`'s model, so forward kinematics gives world
placements directly). The link's collision shapes and the rings of the joints that move
it are children with constant placements, so a frame of the scene needs one placement per
link, whatever the number of shapes.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from coop_qp.arms.packages import collision_geometry
from coop_qp.arms.robot import Robot
from coop_qp.exceptions import RobotDataError
from coop_qp.visualization.arrows import rotation_onto
from coop_qp.visualization.meshes import CollisionShape, geometry_shapes


@dataclass(frozen=True)
class JointMarker:
    """A joint ring, drawn around the joint axis and coloured by the joint's torque ratio.

    Attributes:
        joint: index of the joint in the arm's ``q``.
        name: joint name.
        placement: (4, 4) ring placement in its link's frame; local z is the joint axis.
    """

    joint: int
    name: str
    placement: np.ndarray


@dataclass(frozen=True)
class LinkVisual:
    """One drawn link: its frame in the Pinocchio model, its shapes and its joint rings."""

    name: str
    frame_id: int
    shapes: tuple[CollisionShape, ...]
    joints: tuple[JointMarker, ...]


class ArmVisual:
    """The drawable links of an arm and their world placements.

    Args:
        robot: the arm; the collision ``GeometryModel`` Pinocchio builds from its URDF is
            drawn. The viewer keeps its own Pinocchio data, so it never disturbs the
            controller's.
    """

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        shapes_by_link: dict[str, list[CollisionShape]] = defaultdict(list)
        full_model, geometry = collision_geometry(robot.definition)
        for shape in geometry_shapes(full_model, geometry):
            shapes_by_link[shape.link].append(shape)

        body_frames = {
            f.name: i for i, f in enumerate(self.model.frames) if f.type == pin.FrameType.BODY
        }
        missing = sorted(set(shapes_by_link) - set(body_frames))
        if missing:
            raise RobotDataError(
                f"links {missing} have collision geometry but no body frame in the Pinocchio "
                f"model of {robot.name!r}."
            )

        pin.forwardKinematics(self.model, self.data, pin.neutral(self.model))
        joints_by_frame: dict[int, list[JointMarker]] = defaultdict(list)
        for jid in range(1, self.model.njoints):
            host = next(
                (
                    i
                    for i, f in enumerate(self.model.frames)
                    if f.type == pin.FrameType.BODY and f.parentJoint == jid
                ),
                None,
            )
            if host is None:
                continue
            S = np.asarray(self.data.joints[jid].S).reshape(6, -1)[:, 0]
            axis = S[3:] if np.linalg.norm(S[3:]) > 1e-9 else S[:3]
            in_joint = pin.SE3(rotation_onto([0.0, 0.0, 1.0], axis), np.zeros(3))
            placement = (self.model.frames[host].placement.inverse() * in_joint).homogeneous
            joints_by_frame[host].append(
                JointMarker(self.model.idx_vs[jid], self.model.names[jid], placement)
            )

        links = []
        for name, fid in sorted(body_frames.items(), key=lambda item: item[1]):
            shapes = tuple(shapes_by_link.get(name, ()))
            joints = tuple(joints_by_frame.get(fid, ()))
            if shapes or joints:
                links.append(LinkVisual(name, fid, shapes, joints))
        self.links: tuple[LinkVisual, ...] = tuple(links)

    @property
    def name(self) -> str:
        """The arm's name in the team."""
        return self.robot.name

    def link_placements(self, q: npt.ArrayLike) -> np.ndarray:
        """World placements (L, 4, 4) of :attr:`links` at joint positions ``q`` [rad]."""
        q = np.asarray(q, dtype=float)
        self.robot.check_state(q)
        pin.framesForwardKinematics(self.model, self.data, q)
        return np.array([self.data.oMf[link.frame_id].homogeneous for link in self.links])
