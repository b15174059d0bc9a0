"""The team as a Meshcat scene: arms, object, grasp frames, force arrows, torque rings.

:class:`TeamScene` is a description, not a connection: it turns the team into meshcat
commands (plain dicts, see :mod:`coop_qp.visualization.threejs`) and a state of the run
into a :class:`SceneFrame` of node placements and colours. The live viewer sends those
to a meshcat server; the replay writer turns a run's frames into one animation.

What is drawn (world frame, z up):

* each arm's collision meshes at its base pose, grey, with a ring around each joint axis
  coloured by the joint's torque ratio ``|tau| / tau_limit``: green 0, yellow 0.5, red 1;
* the object as an orange box with its frame (red x, green y, blue z), and each grasp
  (hand) frame as a smaller triad; the desired object frame as a pale triad;
* per hand, from the grasp point, a blue arrow for the force the hand applies to the
  object and a thinner purple arrow for its internal (squeezing) part, both ``|f| / k``
  long with ``k = newtons_per_metre``; they are drawn over everything (no depth test),
  since the internal forces point into the box;
* a legend above the object's start: a black reference arrow of 0.1 m labelled with its
  force;
* friction grasps: each pad's friction pyramid, contact points and their forces, coloured
  by the pad's margin to its cone (:mod:`coop_qp.visualization.contact_view`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from coop_qp.arms.robot import Robot
from coop_qp.visualization import colors
from coop_qp.visualization import contact_view as cv
from coop_qp.visualization import threejs as js
from coop_qp.visualization.arm_visual import ArmVisual
from coop_qp.visualization.arrows import ArrowShape, arrow_pose
from coop_qp.visualization.meshes import CollisionShape, ShapeKind

ROOT = "/meshcat/coop_qp"
LEGEND_ARROW_LENGTH = 0.1  # [m]
_RX90 = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])  # y -> z


@dataclass(frozen=True)
class SceneStyle:
    """How the scene is drawn.

    Attributes:
        newtons_per_metre: force drawing scale k [N/m]: a force arrow is ``|f| / k`` long.
        arrow: force arrow dimensions [m] (internal-force arrows are 0.7 times as thick).
        ring_radius: joint ring radius [m], a little more than the links' radius.
        ring_tube: joint ring thickness (tube radius) [m].
        object_opacity: opacity of the object box, in (0, 1].
        show_desired: draw the desired object frame when the state has one.
    """

    newtons_per_metre: float = 100.0
    arrow: ArrowShape = field(default_factory=ArrowShape)
    ring_radius: float = 0.075
    ring_tube: float = 0.011
    object_opacity: float = 0.9
    show_desired: bool = True

    def __post_init__(self) -> None:
        for name in ("newtons_per_metre", "ring_radius", "ring_tube"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"SceneStyle.{name} must be positive, got {value!r}.")
        if not 0 < self.object_opacity <= 1:
            raise ValueError(
                f"SceneStyle.object_opacity must be in (0, 1], got {self.object_opacity!r}."
            )


@dataclass(frozen=True)
class ViewState:
    """What the scene shows at one instant.

    Attributes:
        q: per arm, joint positions (n_i,) [rad].
        object_pose: (4, 4) object frame placement in the world.
        forces: (N, 3) force each hand applies to the object [N], world axes.
        internal_forces: (N, 3) internal (squeezing) part of ``forces`` [N], world axes.
        torque_ratio: per arm, ``|tau| / tau_limit`` (n_i,) [-].
        desired_pose: (4, 4) desired object frame placement, or None.
        contacts: per arm, its pad's contacts (None for a weld); None: no pads drawn.
        push: a push on the object: (point (3,) [m] world, force (3,) [N] world axes),
            drawn as a red arrow ending at the point; None: no push now.
    """

    q: tuple[np.ndarray, ...]
    object_pose: np.ndarray
    forces: np.ndarray
    internal_forces: np.ndarray
    torque_ratio: tuple[np.ndarray, ...]
    desired_pose: np.ndarray | None = None
    contacts: tuple[cv.ContactView | None, ...] | None = None
    push: tuple[np.ndarray, np.ndarray] | None = None


@dataclass(frozen=True)
class SceneFrame:
    """Node placements and colours of the scene at one instant.

    Attributes:
        transforms: node path -> (4, 4) placement in the node's parent; may scale its axes.
        colours: node path -> (3,) RGB in [0, 1] of the node's material.
    """

    transforms: dict[str, np.ndarray]
    colours: dict[str, np.ndarray]


def _node_name(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name) or "arm"


def _triad(length: float, *, key: str, pale: bool = False) -> js.Json:
    points = np.array([[0, 0, 0], [1, 0, 0], [0, 0, 0], [0, 1, 0], [0, 0, 0], [0, 0, 1]]) * length
    rgb = np.array([[0.9, 0.1, 0.1], [0.1, 0.7, 0.1], [0.1, 0.2, 0.9]])
    if pale:
        rgb = 0.45 * rgb + 0.55
    return js.object_json(
        "LineSegments",
        js.line_segments_geometry(points, np.repeat(rgb, 2, axis=0)),
        js.line_material(),
        key=key,
    )


def _shape_object(shape: CollisionShape, key: str) -> js.Json:
    material = js.phong(colors.ARM_COLOUR, flat=True)
    if shape.kind is ShapeKind.MESH:
        return js.object_json(
            "Mesh", js.triangle_mesh(shape.mesh()), material, key=key, matrix=shape.origin
        )
    if shape.kind is ShapeKind.BOX:
        geometry = js.box(shape.size)
        matrix = shape.origin
    elif shape.kind is ShapeKind.CYLINDER:
        radius, length = shape.size
        geometry = js.cylinder(length, radius, radius)
        matrix = shape.origin @ _RX90  # URDF cylinders lie along z, three.js ones along y
    else:
        geometry = js.sphere(shape.size[0])
        matrix = shape.origin
    return js.object_json("Mesh", geometry, material, key=key, matrix=matrix)


class TeamScene:
    """Meshcat description of a team carrying one box.

    Args:
        arms: the arms (base poses folded into their models).
        object_size: box edge lengths (3,) [m], along the object frame's axes.
        grasps: per arm, the hand frame placement in the object frame.
        style: drawing options.
        pyramid_friction: per arm, the friction coefficient of its pad's pyramid (``mu_c``)
            or None for a weld; None: no pads.
    """

    def __init__(
        self,
        arms: Sequence[Robot],
        object_size: npt.ArrayLike,
        grasps: Sequence[pin.SE3 | npt.ArrayLike],
        style: SceneStyle | None = None,
        pyramid_friction: Sequence[float | None] | None = None,
        pushes: bool = False,
    ) -> None:
        if len(grasps) != len(arms) or not arms:
            raise ValueError(f"need one grasp per arm, got {len(grasps)} for {len(arms)} arms.")
        size = np.asarray(object_size, dtype=float)
        if size.shape != (3,) or not np.all(np.isfinite(size)) or np.any(size <= 0):
            raise ValueError(f"object_size must be three positive lengths [m], got {size!r}.")
        self.style = style or SceneStyle()
        self.object_size = size
        self.arms = [ArmVisual(r) for r in arms]
        self.grasps = [
            g.homogeneous if isinstance(g, pin.SE3) else np.asarray(g, float) for g in grasps
        ]
        self.pyramid_friction = list(pyramid_friction or [None] * len(arms))
        self.show_push = pushes  # draw the push arrow (runs with [perturbations] pushes)
        if len(self.pyramid_friction) != len(arms):
            raise ValueError(
                f"need one pyramid_friction (or None) per arm, got {len(self.pyramid_friction)}."
            )
        names = [_node_name(a.name) for a in self.arms]
        if len(set(names)) != len(names):
            names = [f"{n}_{i}" for i, n in enumerate(names)]
        self.arm_names = names
        self._arm_paths = [f"{ROOT}/arms/{n}" for n in names]
        self._link_paths = [
            [f"{p}/{_node_name(link.name)}" for link in arm.links]
            for p, arm in zip(self._arm_paths, self.arms, strict=True)
        ]
        self._ring_paths = [
            {
                marker.joint: f"{path}/ring_{_node_name(marker.name)}"
                for link, path in zip(arm.links, paths, strict=True)
                for marker in link.joints
            }
            for arm, paths in zip(self.arms, self._link_paths, strict=True)
        ]

    # --- paths ---------------------------------------------------------------------------

    @property
    def object_path(self) -> str:
        """Node of the object frame (the box and the grasp triads are its children)."""
        return f"{ROOT}/object"

    @property
    def desired_path(self) -> str:
        """Node of the desired object frame triad."""
        return f"{ROOT}/desired"

    def link_paths(self, arm: int) -> list[str]:
        """Nodes of arm ``arm``'s links, in the order of :attr:`ArmVisual.links`."""
        return list(self._link_paths[arm])

    def ring_path(self, arm: int, joint: int) -> str:
        """Node of the ring of joint ``joint`` (index in q) of arm ``arm``."""
        try:
            return self._ring_paths[arm][joint]
        except KeyError:
            raise ValueError(f"arm {self.arm_names[arm]!r} has no drawn joint {joint}.") from None

    def contact_path(self, arm: int) -> str:
        """Node under which arm ``arm``'s pad contacts are drawn."""
        return f"{ROOT}/contacts/{self.arm_names[arm]}"

    def arrow_path(self, arm: int, internal: bool = False) -> str:
        """Node of the applied (or internal) force arrow of arm ``arm``'s hand."""
        return f"{ROOT}/forces/{self.arm_names[arm]}/{'internal' if internal else 'applied'}"

    @property
    def push_path(self) -> str:
        """Node of the arrow of the push on the object."""
        return f"{ROOT}/push"

    # --- commands ------------------------------------------------------------------------

    def setup_commands(self, initial: ViewState) -> list[js.Json]:
        """Commands that build the whole scene, placed at ``initial``.

        They clear what a previous scene left under ``/meshcat/coop_qp``, set a light
        background, aim the camera at the object and place the legend in front of it.
        """
        cmds: list[js.Json] = [js.delete(ROOT)]
        cmds += [
            js.set_property("/Background", "top_color", list(colors.BACKGROUND_TOP)),
            js.set_property("/Background", "bottom_color", list(colors.BACKGROUND_BOTTOM)),
        ]
        cmds += self._arm_objects()
        cmds += self._object_objects()
        cmds += self._arrow_objects()
        if self.show_push:
            cmds += self._arrow(self.push_path, colors.PUSH_COLOUR, 1.3, 13)
        cmds += self._contact_objects()
        cmds += self._legend_commands(initial.object_pose)
        cmds += self.camera_commands(initial.object_pose[:3, 3])
        cmds += self.frame_commands(self.frame(initial))
        return cmds

    def _arm_objects(self) -> list[js.Json]:
        cmds = []
        ring = js.torus(self.style.ring_radius, self.style.ring_tube)
        for a, arm in enumerate(self.arms):
            for link, path in zip(arm.links, self._link_paths[a], strict=True):
                for k, shape in enumerate(link.shapes):
                    cmds.append(
                        js.set_object(f"{path}/shape{k}", _shape_object(shape, f"{path}/{k}"))
                    )
                for marker in link.joints:
                    rpath = self.ring_path(a, marker.joint)
                    idle = colors.rgb_to_hex(colors.torque_ratio_colours(0.0))
                    obj = js.object_json("Mesh", ring, js.phong(idle, shininess=60.0), key=rpath)
                    cmds.append(js.set_object(rpath, obj))
                    cmds.append(js.set_transform(rpath, marker.placement))
        return cmds

    def _object_objects(self) -> list[js.Json]:
        p = self.object_path
        half = 0.5 * float(np.max(self.object_size))
        box = js.object_json(
            "Mesh",
            js.box(self.object_size),
            js.phong(colors.OBJECT_COLOUR, self.style.object_opacity),
            key=f"{p}/box",
        )
        cmds = [js.set_object(f"{p}/box", box)]
        cmds.append(js.set_object(f"{p}/frame", _triad(half + 0.08, key=f"{p}/frame")))
        for name, grasp in zip(self.arm_names, self.grasps, strict=True):
            gpath = f"{p}/grasps/{name}"
            cmds.append(js.set_object(gpath, _triad(0.08, key=gpath)))
            cmds.append(js.set_transform(gpath, grasp))
        if self.style.show_desired:
            d = self.desired_path
            cmds.append(js.set_object(d, _triad(half + 0.08, key=d, pale=True)))
            cmds.append(js.set_property(d, "visible", False))
        return cmds

    def _arrow(self, path: str, colour: int, thickness: float, order: int) -> list[js.Json]:
        s = self.style.arrow
        shaft = js.cylinder(1.0, thickness * s.shaft_radius, thickness * s.shaft_radius, 16)
        head = js.cylinder(s.head_length, 0.0, thickness * s.head_radius, 16)
        # Overlays: no depth test, and in three.js's transparent pass (drawn after the box,
        # in render order), so that arrows inside the box stay visible.
        material = js.phong(colour, depth_test=False, shininess=10.0)
        material["transparent"] = True
        return [
            js.set_object(
                f"{path}/shaft",
                js.object_json("Mesh", shaft, material, key=f"{path}/shaft", render_order=order),
            ),
            js.set_object(
                f"{path}/head",
                js.object_json("Mesh", head, material, key=f"{path}/head", render_order=order),
            ),
        ]

    def _arrow_objects(self) -> list[js.Json]:
        cmds = []
        for a in range(len(self.arms)):
            cmds += self._arrow(self.arrow_path(a), colors.FORCE_COLOUR, 1.0, 10)
            cmds += self._arrow(self.arrow_path(a, internal=True), colors.INTERNAL_COLOUR, 0.7, 11)
        return cmds

    def _contact_objects(self) -> list[js.Json]:
        cmds = []
        for a, mu in enumerate(self.pyramid_friction):
            if mu is None:
                continue
            base = self.contact_path(a)
            cmds.append(js.set_object(f"{base}/pyramid", cv.pyramid_object(mu, f"{base}/pyr")))
            point = js.object_json(
                "Mesh", js.sphere(cv.POINT_RADIUS, 8), js.phong(0x202020), key=f"{base}/point"
            )
            for k in range(cv.MAX_POINTS):
                cmds.append(js.set_object(f"{base}/point{k}", point))
                cmds += self._arrow(f"{base}/force{k}", colors.FORCE_COLOUR, 0.35, 12)
        return cmds

    def _contact_transforms(
        self, views: Sequence[cv.ContactView | None]
    ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        transforms: dict[str, np.ndarray] = {}
        colours: dict[str, np.ndarray] = {}
        k = self.style.newtons_per_metre
        for a, view in enumerate(views):
            if self.pyramid_friction[a] is None or view is None:
                continue
            base = self.contact_path(a)
            transforms[f"{base}/pyramid"] = cv.pyramid_placement(
                view.placement, view.normal_force, k
            )
            colours[f"{base}/pyramid"] = cv.margin_colour(view.margin)
            for j, (sphere, group, shaft, head) in enumerate(cv.point_placements(view, k)):
                transforms[f"{base}/point{j}"] = sphere
                transforms[f"{base}/force{j}"] = group
                transforms[f"{base}/force{j}/shaft"] = shaft
                transforms[f"{base}/force{j}/head"] = head
        return transforms, colours

    def _legend_commands(self, object_pose: np.ndarray) -> list[js.Json]:
        """A reference arrow of 0.1 m above the object's start, along +y, labelled in N."""
        p = f"{ROOT}/legend"
        k = self.style.newtons_per_metre
        force = LEGEND_ARROW_LENGTH * k
        centre = np.asarray(object_pose, dtype=float)[:3, 3]
        lift = 0.5 * float(np.max(self.object_size)) + 0.22
        start = centre + np.array([0.0, -0.5 * LEGEND_ARROW_LENGTH, lift])
        pose = arrow_pose(start, [0.0, force, 0.0], k, self.style.arrow)
        cmds = self._arrow(f"{p}/arrow", colors.REFERENCE_COLOUR, 1.0, 0)
        for cmd in cmds:  # an ordinary opaque object, not an overlay
            cmd["object"]["materials"][0].update(depthTest=True, depthWrite=True, transparent=False)
        cmds += [
            js.set_transform(f"{p}/arrow", pose.group),
            js.set_transform(f"{p}/arrow/shaft", pose.shaft),
            js.set_transform(f"{p}/arrow/head", pose.head),
        ]
        material, texture = js.text_material(f"{force:g} N")
        label = js.object_json(
            "Mesh", js.plane(0.2, 0.2), material, key=f"{p}/label", texture=texture
        )
        cmds.append(js.set_object(f"{p}/label", label))
        # Upright, read from the front (+x): text right = +y, text up = +z.
        place = np.eye(4)
        place[:3, :3] = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
        place[:3, 3] = centre + np.array([0.0, 0.0, lift + 0.035])
        cmds.append(js.set_transform(f"{p}/label", place))
        return cmds

    def camera_commands(
        self, target: npt.ArrayLike, offset: npt.ArrayLike = (0.95, 0.28, 0.62)
    ) -> list[js.Json]:
        """Aim meshcat's default camera at ``target`` [m] from ``target + offset`` (world)."""
        target = np.asarray(target, dtype=float)
        ox, oy, oz = (float(v) for v in np.asarray(offset, dtype=float))
        pivot = np.eye(4)
        pivot[:3, 3] = target
        return [
            js.set_transform("/Cameras/default", pivot),
            # The camera node is y-up: world (x, y, z) is (x, z, -y) there.
            js.set_property("/Cameras/default/rotated/<object>", "position", [ox, oz, -oy]),
        ]

    # --- frames --------------------------------------------------------------------------

    def frame(self, state: ViewState) -> SceneFrame:
        """Node placements and colours showing ``state``."""
        if len(state.q) != len(self.arms) or len(state.torque_ratio) != len(self.arms):
            raise ValueError(f"state has {len(state.q)} arms, the scene {len(self.arms)}.")
        n = len(self.arms)
        if state.forces.shape != (n, 3) or state.internal_forces.shape != (n, 3):
            raise ValueError(
                f"forces must be ({n}, 3) [N], got {state.forces.shape} and "
                f"{state.internal_forces.shape}."
            )
        transforms: dict[str, np.ndarray] = {}
        colours: dict[str, np.ndarray] = {}
        for a, arm in enumerate(self.arms):
            placements = arm.link_placements(state.q[a])
            ratio = np.asarray(state.torque_ratio[a], dtype=float)
            if ratio.shape != (arm.robot.nv,):
                raise ValueError(
                    f"arm {self.arm_names[a]!r}: torque_ratio needs {arm.robot.nv} values, "
                    f"got {ratio.shape}."
                )
            rgb = colors.torque_ratio_colours(ratio)
            for link, path, placement in zip(
                arm.links, self._link_paths[a], placements, strict=True
            ):
                transforms[path] = placement
                for marker in link.joints:
                    colours[self.ring_path(a, marker.joint)] = rgb[marker.joint]
        pose = np.asarray(state.object_pose, dtype=float)
        transforms[self.object_path] = pose
        if self.style.show_desired and state.desired_pose is not None:
            transforms[self.desired_path] = np.asarray(state.desired_pose, dtype=float)
        k = self.style.newtons_per_metre
        for a, grasp in enumerate(self.grasps):
            origin = (pose @ grasp)[:3, 3]
            for internal, force in ((False, state.forces[a]), (True, state.internal_forces[a])):
                path = self.arrow_path(a, internal)
                arrow = arrow_pose(origin, force, k, self.style.arrow)
                transforms[path] = arrow.group
                transforms[f"{path}/shaft"] = arrow.shaft
                transforms[f"{path}/head"] = arrow.head
        if self.show_push:
            point, force = (pose[:3, 3], np.zeros(3)) if state.push is None else state.push
            tip = np.asarray(point, dtype=float)
            f = np.asarray(force, dtype=float)
            arrow = arrow_pose(tip - f / k, f, k, self.style.arrow)  # ends at the point
            transforms[self.push_path] = arrow.group
            transforms[f"{self.push_path}/shaft"] = arrow.shaft
            transforms[f"{self.push_path}/head"] = arrow.head
        if state.contacts is not None:
            more, pad_colours = self._contact_transforms(state.contacts)
            transforms.update(more)
            colours.update(pad_colours)
        return SceneFrame(transforms=transforms, colours=colours)

    def frame_commands(
        self, frame: SceneFrame, previous: SceneFrame | None = None
    ) -> list[js.Json]:
        """Commands that show ``frame``; with ``previous``, only what changed since it."""
        cmds = []
        for path, matrix in frame.transforms.items():
            if previous is not None:
                old = previous.transforms.get(path)
                if old is not None and float(np.max(np.abs(old - matrix))) <= 1e-6:
                    continue
            cmds.append(js.set_transform(path, matrix))
        if (
            self.style.show_desired
            and self.desired_path in frame.transforms
            and (previous is None or self.desired_path not in previous.transforms)
        ):
            cmds.append(js.set_property(self.desired_path, "visible", True))
        for path, rgb in frame.colours.items():
            if previous is not None:
                old = previous.colours.get(path)
                if old is not None and np.max(np.abs(old - rgb)) < 0.5 / 255:
                    continue
            cmds.append(js.set_property(path, "color", [float(c) for c in rgb] + [1.0]))
        return cmds
