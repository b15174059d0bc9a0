"""Pushes: wrenches applied to the object by the world, in MuJoCo.

Model: a push acts during the simulation steps ``k`` with ``k0 <= k < k0 + n``,
``k0 = round(at_s / dt)``, ``n = max(1, round(duration_s / dt))``: a force ``F`` [N] (world
axes) at a point ``p`` of the object (object frame) and a pure torque ``T`` [N m] (world axes).
Its impulse is ``F n dt``: a push of ``F`` for ``T_p`` seconds changes the momentum of whatever
it moves by ``F T_p`` (tested in MuJoCo). Overlapping pushes add.

MuJoCo's ``xfrc_applied`` of a body is a force at the body's centre of mass and a torque,
both in world axes (``mj_xfrcAccumulate`` applies it at ``xipos``), so a force at ``P`` becomes
``[F; T + (P - c) x F]`` with ``c`` the true centre of mass at the step's state.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from coop_qp.scenario.perturbations import PushSpec
from coop_qp.simulation.mujoco_scene import Scene
from coop_qp.spatial import cross


@dataclass(frozen=True)
class AppliedPush:
    """The push of one step.

    Attributes:
        force: (3,) total force [N], world axes.
        torque: (3,) total moment about ``point`` [N m], world axes.
        point: (3,) where the force acts [m], world (the first active push's point).
    """

    force: np.ndarray
    torque: np.ndarray
    point: np.ndarray


class PushSchedule:
    """The pushes of a run in simulation steps (module docstring).

    Args:
        pushes: the task's pushes.
        dt: the simulation step [s].
    """

    def __init__(self, pushes: Sequence[PushSpec], dt: float) -> None:
        self.pushes = tuple(pushes)
        self.windows = [
            (int(round(p.at_s / dt)), max(1, int(round(p.duration_s / dt)))) for p in self.pushes
        ]

    @property
    def active(self) -> bool:
        return bool(self.pushes)

    def at(self, k: int, scene: Scene) -> AppliedPush | None:
        """The push of step ``k`` at the scene's current state, or None."""
        if not any(k0 <= k < k0 + n for k0, n in self.windows):
            return None  # most steps: no pose to read
        pose = scene.object_pose()
        force, torque, point = np.zeros(3), np.zeros(3), None
        for p, (k0, n) in zip(self.pushes, self.windows, strict=True):
            if k0 <= k < k0 + n:
                where = pose.act(p.point)
                if point is None:
                    point = where
                force += p.force_N
                torque += p.torque_Nm + cross(where - point, p.force_N)
        if point is None:
            return None
        return AppliedPush(force, torque, point)

    def apply(self, k: int, scene: Scene) -> AppliedPush | None:
        """Set the object's ``xfrc_applied`` for step ``k`` (zero when no push acts)."""
        push = self.at(k, scene)
        body = scene.object_body
        if push is None:
            scene.data.xfrc_applied[body] = 0.0
            return None
        com = scene.object_pose().act(scene.object.com)
        scene.data.xfrc_applied[body, :3] = push.force
        scene.data.xfrc_applied[body, 3:] = push.torque + cross(push.point - com, push.force)
        return push
