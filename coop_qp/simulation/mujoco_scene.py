"""The MuJoCo scene of a team, built in-process with ``mujoco.MjSpec`` from the same URDFs.

N arms at their base poses, the object as a free body, one weld equality constraint per
weld grasp (a friction pad per contact grasp, :mod:`coop_qp.simulation.contacts`) and one
torque actuator per joint whose force range is the joint's torque limit.

Choices, and why:

* URDFs are read with ``fusestatic`` and ``inertiafromgeom`` off (and no mass/inertia
  bounds or balancing), so the bodies and inertias are exactly Pinocchio's. The URDF text
  is :func:`coop_qp.arms.packages.prepare_urdf`'s: visuals dropped, ``package://`` URIs
  resolved through the robot's package folders, non-STL collision meshes converted to STL.
* Contacts are disabled unless a grasp is a pad (then only pad-object pairs collide,
  :mod:`coop_qp.simulation.contacts`): the welds model the grasp, and the arms' own collision meshes
  would otherwise touch the object and each other at the grasp. The meshes stay as geoms
  for visualisation.
* Welds are stiff: ``solref = (2 dt, 1)`` (MuJoCo's stiffest stable time constant for the
  step, critically damped) and ``solimp = (0.9999, 0.9999, 0.001)``, so the constraint
  behaves as a rigid grasp (regulariser 1e-4 of the constraint-space inertia) and the
  measured weld wrenches are the rigid-body ones to within a fraction of a percent.
* MuJoCo scales a constraint's regulariser by the inverse inertia of the bodies it
  joins, evaluated for each arm alone at ``qpos0``. The xArm7's wrist is so light
  (rotational inverse weight 2.4e3) that its weld became soft in rotation (10 % error in
  the object acceleration against the rigid model). The hands' inverse weights are capped
  at the object's, which is what the hand carries: 0.7 %.
* Integrator ``implicitfast``: joint damping declared in the URDFs (10 N m s/rad on the
  xArm7) is integrated implicitly, which keeps 1 kHz stable; Coriolis terms are explicit.
* Joint dry friction (URDF ``friction``) is imported as MuJoCo ``frictionloss``, with the
  same stiff ``solref``/``solimp`` as the welds. With MuJoCo's default soft friction
  (``solref = 0.02``) a loaded joint creeps as if viscous, and in the closed chain the
  xArm7's 1 N m friction let the three-arm task drift 2.6 mm and 0.019 rad; stiff, it
  sticks like dry friction (0.16 mm, 0.001 rad).
* Joint position limits get the same stiff ``solref``/``solimp``. With MuJoCo's soft
  default a Panda that a runaway controller pushed into its limit went 0.2 rad past it for
  957 ticks; stiff, a limit holds (the metrics count the ticks past it). A run that stays
  inside its limits is unaffected.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
import numpy.typing as npt
import pinocchio as pin

from coop_qp.arms.packages import prepare_urdf
from coop_qp.arms.robot import Robot
from coop_qp.exceptions import ModelMismatchError, RobotDataError, SceneModelError
from coop_qp.models.contact import ContactPad
from coop_qp.models.rigid_object import RigidObject
from coop_qp.simulation.contacts import (
    FIXTURE,
    ContactSettings,
    PadContacts,
    add_pad,
    pad_geom_name,
    read_pad_contacts,
)
from coop_qp.spatial import cross

_COMPILER_TAG = (
    '<mujoco><compiler fusestatic="false" inertiafromgeom="false" strippath="false" '
    'discardvisual="true" balanceinertia="false" boundmass="0" boundinertia="0"/></mujoco>'
)
OBJECT_BODY = "object"
OBJECT_GEOM = "object_box"


@dataclass(frozen=True)
class WeldSettings:
    """MuJoCo soft-constraint parameters of the grasp welds (see module docstring).

    ``timeconst = None`` means two simulation steps.
    """

    timeconst: float | None = None  # [s]
    dampratio: float = 1.0
    solimp: tuple[float, float, float] = (0.9999, 0.9999, 0.001)


def arm_spec(robot: Robot) -> mujoco.MjSpec:
    """An ``MjSpec`` of one arm read from its URDF, with locked joints welded in place."""
    prepared = prepare_urdf(robot.definition)
    text = prepared.mujoco_xml.replace("</robot>", _COMPILER_TAG + "</robot>")
    try:
        spec = mujoco.MjSpec.from_string(text)
        spec.compile()  # errors named here, with the URDF, not later in the team's scene
    except ValueError as exc:
        hint = (
            " Every moving link needs a positive mass and principal inertias that satisfy the "
            "triangle inequality: MuJoCo does not fix them here (inertiafromgeom and "
            "balanceinertia are off, so that its inertias are the URDF's, as Pinocchio's are)."
            if "mass" in str(exc) or "inertia" in str(exc)
            else ""
        )
        raise RobotDataError(
            f"MuJoCo cannot load {prepared.path} (robot {robot.definition.name!r}): {exc}.{hint}"
        ) from exc
    for name, value in robot.definition.locked_joints.items():
        joint = spec.joint(name)
        body = joint.parent
        axis = np.asarray(joint.axis, dtype=float)
        if joint.type == mujoco.mjtJoint.mjJNT_SLIDE:
            body.pos = np.asarray(body.pos) + _quat_rotate(np.asarray(body.quat), axis * value)
        elif joint.type == mujoco.mjtJoint.mjJNT_HINGE:
            dq = np.empty(4)
            mujoco.mju_axisAngle2Quat(dq, axis, value)
            out = np.empty(4)
            mujoco.mju_mulQuat(out, np.asarray(body.quat, dtype=float), dq)
            body.quat = out
        spec.delete(joint)
    return spec


def _quat_rotate(quat: np.ndarray, v: np.ndarray) -> np.ndarray:
    out = np.empty(3)
    mujoco.mju_rotVecQuat(out, v, quat)
    return out


def _quat_wxyz(rotation: np.ndarray) -> np.ndarray:
    q = pin.Quaternion(rotation)
    return np.array([q.w, q.x, q.y, q.z])


class Scene:
    """A compiled MuJoCo model and data of a team, with named slices.

    Args:
        arms: the arms, at their base poses.
        obj: the true object (what the simulator uses, whatever the controller believes).
        object_pose: initial placement of the object frame.
        grasps: per arm, the hand (end-effector) frame placement in the object frame.
        timestep: simulation step [s].
        welds: weld stiffness settings.
        pads: per arm, the friction pad of a contact grasp, or None for a weld (default:
            every grasp a weld).
        contacts: pad-object contact settings.
    """

    def __init__(
        self,
        arms: Sequence[Robot],
        obj: RigidObject,
        object_pose: pin.SE3,
        grasps: Sequence[pin.SE3],
        timestep: float = 1e-3,
        welds: WeldSettings | None = None,
        pads: Sequence[ContactPad | None] | None = None,
        contacts: ContactSettings | None = None,
    ) -> None:
        if len(grasps) != len(arms):
            raise ValueError(f"need one grasp per arm, got {len(grasps)} for {len(arms)} arms.")
        pads = list(pads) if pads is not None else [None] * len(arms)
        if len(pads) != len(arms):
            raise ValueError(f"need one pad (or None) per arm, got {len(pads)} for {len(arms)}.")
        self.pads = pads
        self.has_contacts = any(p is not None for p in pads)
        welds = welds or WeldSettings()
        contacts = contacts or ContactSettings()
        self.arms = list(arms)
        self.object = obj
        self.prefixes = [f"arm{i}/" for i in range(len(arms))]
        timeconst = welds.timeconst if welds.timeconst is not None else 2 * timestep
        spec = self._options(timestep, contacts)
        self._add_arms(spec)
        self._add_object(spec, object_pose)
        self._add_grasps(spec, grasps, timestep, timeconst, welds, contacts)
        self.spec = spec
        try:
            self.model = spec.compile()
        except ValueError as exc:  # MuJoCo's compiler: the library boundary
            raise SceneModelError(
                "MuJoCo refuses the team's model ("
                + " ".join(str(exc).replace("Error:", "").split())
                + "): a value of the task (the object's mass, inertia or size, a pad, a base "
                "pose) is outside what MuJoCo accepts; change it."
            ) from exc
        self._index()
        self._stiffen(timeconst, welds)
        self.data = mujoco.MjData(self.model)
        self.set_object_pose(object_pose)
        # What reset() returns to (deep copies: MuJoCo's copy of a model and of a data).
        self._model0 = copy.copy(self.model)
        self._data0 = copy.copy(self.data)

    def reset(self) -> None:
        """Back to exactly the state the constructor left, for another run of the same
        team: ``model`` as compiled (a run's perturbations scale its link masses, a
        fixture moves its weld), ``data`` as new (time, state, controls, applied forces,
        warm starts). Fresh copies: objects built on the previous ``model`` or ``data``
        keep theirs."""
        self.model = copy.copy(self._model0)
        self.data = copy.copy(self._data0)

    # -- building the model --------------------------------------------------------------

    def _options(self, timestep: float, contacts: ContactSettings) -> mujoco.MjSpec:
        """A spec with the solver options: implicitfast at ``timestep``, inertias as the URDF
        gives them (no fusing, none from geoms); contacts off unless pads hold the object."""
        spec = mujoco.MjSpec()
        spec.modelname = "coop_qp_team"
        spec.option.timestep = timestep
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        spec.option.jacobian = mujoco.mjtJacobian.mjJAC_DENSE
        if self.has_contacts:
            spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
            spec.option.noslip_iterations = contacts.noslip_iterations
        else:
            spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
        spec.option.gravity = [0.0, 0.0, -9.81]
        spec.compiler.fusestatic = False
        spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
        return spec

    def _add_arms(self, spec: mujoco.MjSpec) -> None:
        """Every arm's URDF at its base pose, with a torque motor per joint limited to the
        robot's (possibly overridden) torque limits."""
        for robot, prefix in zip(self.arms, self.prefixes, strict=True):
            frame = spec.worldbody.add_frame(
                pos=robot.base.translation, quat=_quat_wxyz(robot.base.rotation)
            )
            spec.attach(arm_spec(robot), frame=frame, prefix=prefix)
            for name, limit in zip(robot.joint_names, robot.limits.torque, strict=True):
                spec.add_actuator(
                    name=f"{prefix}{name}_motor",
                    target=prefix + name,
                    trntype=mujoco.mjtTrn.mjTRN_JOINT,
                    gainprm=[1.0] + [0.0] * 9,
                    ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE,
                    ctrlrange=[-limit, limit],
                )
                # The URDF importer sets the joint's force range from the URDF effort; use
                # the robot's limits for both.
                spec.joint(prefix + name).actfrcrange = [-limit, limit]

    def _add_object(self, spec: mujoco.MjSpec, object_pose: pin.SE3) -> None:
        """The object: a free body with the true inertial parameters and a box geom."""
        obj = self.object
        body = spec.worldbody.add_body(
            name=OBJECT_BODY,
            pos=object_pose.translation,
            quat=_quat_wxyz(object_pose.rotation),
        )
        body.add_freejoint(name="object_free")
        body.mass = obj.mass
        body.ipos = obj.com
        body.fullinertia = obj.inertia[[0, 1, 2, 0, 0, 1], [0, 1, 2, 1, 2, 2]]
        body.explicitinertial = True
        body.add_geom(
            name=OBJECT_GEOM,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=obj.size / 2,
            rgba=[0.85, 0.55, 0.2, 1.0],
            contype=0,
            conaffinity=0,
            mass=0,
            density=0,
        )

    def _add_grasps(
        self,
        spec: mujoco.MjSpec,
        grasps: Sequence[pin.SE3],
        timestep: float,
        timeconst: float,
        welds: WeldSettings,
        contacts: ContactSettings,
    ) -> None:
        """One weld per grasp (active for weld grasps; for a pad, the pad geom and an inactive
        weld), and with pads the fixture that holds the object while they are pressed."""
        if self.has_contacts:
            for geom in spec.geoms:  # only the explicit pad-object pairs collide
                geom.contype = 0
                geom.conaffinity = 0
        weld = {"solref": [timeconst, welds.dampratio], "solimp": [*welds.solimp, 0.5, 2.0]}
        for robot, prefix, grasp, pad in zip(
            self.arms, self.prefixes, grasps, self.pads, strict=True
        ):
            hand = self._hand_body_name(robot)
            # MuJoCo weld relpose: pose of body2 (object) in body1 (hand frame's body).
            hand_in_body = self._hand_offset(robot)
            rel = hand_in_body * grasp.inverse()
            if pad is not None:
                add_pad(
                    spec,
                    spec.body(prefix + hand),
                    hand_in_body,
                    pad,
                    prefix,
                    OBJECT_GEOM,
                    timestep,
                    contacts,
                )
            spec.add_equality(
                type=mujoco.mjtEq.mjEQ_WELD,
                name=f"{prefix}grasp",
                name1=prefix + hand,
                name2=OBJECT_BODY,
                objtype=mujoco.mjtObj.mjOBJ_BODY,
                data=np.concatenate(
                    [np.zeros(3), rel.translation, _quat_wxyz(rel.rotation), [1.0, 0.0]]
                ),
                active=pad is None,
                **weld,
            )
        if self.has_contacts:
            # Holds the object in place while the pads are pressed (runner.settle).
            spec.add_equality(
                type=mujoco.mjtEq.mjEQ_WELD,
                name=FIXTURE,
                name1=OBJECT_BODY,
                objtype=mujoco.mjtObj.mjOBJ_BODY,
                data=np.concatenate([np.zeros(6), [1.0, 0.0, 0.0, 0.0, 1.0, 0.0]]),
                **weld,
            )

    def _stiffen(self, timeconst: float, welds: WeldSettings) -> None:
        """Make the hands no lighter than the object for the weld solver (a light wrist made
        its weld soft), and dry friction and joint limits as stiff as the welds (MuJoCo's
        soft defaults let friction creep and joints pass their limits)."""
        m = self.model
        obj_weight = m.body_invweight0[self.object_body].copy()
        for robot, prefix in zip(self.arms, self.prefixes, strict=True):
            hand = m.body(prefix + self._hand_body_name(robot)).id
            m.body_invweight0[hand] = np.minimum(m.body_invweight0[hand], obj_weight)
        friction = m.dof_frictionloss > 0
        m.dof_solref[friction] = [timeconst, welds.dampratio]
        m.dof_solimp[friction, :3] = welds.solimp
        limited = m.jnt_limited.astype(bool)
        m.jnt_solref[limited] = [timeconst, welds.dampratio]
        m.jnt_solimp[limited, :3] = welds.solimp

    # -- model layout -------------------------------------------------------------------

    @staticmethod
    def _hand_body_name(robot: Robot) -> str:
        frame = robot.model.frames[robot.ee_frame]
        # With fusestatic off every URDF link is a MuJoCo body, named as the Pinocchio frame
        # of that link (the end-effector frame is a link, or a frame attached to one).
        if frame.type == pin.FrameType.BODY:
            return frame.name
        return robot.model.frames[frame.parentFrame].name

    @staticmethod
    def _hand_offset(robot: Robot) -> pin.SE3:
        frame = robot.model.frames[robot.ee_frame]
        if frame.type == pin.FrameType.BODY:
            return pin.SE3.Identity()
        parent = robot.model.frames[frame.parentFrame]
        return parent.placement.inverse() * frame.placement

    def _index(self) -> None:
        m = self.model
        self.arm_qpos: list[np.ndarray] = []
        self.arm_dofs: list[np.ndarray] = []
        self.arm_actuators: list[np.ndarray] = []
        for robot, prefix in zip(self.arms, self.prefixes, strict=True):
            jids = [m.joint(prefix + n).id for n in robot.joint_names]
            self.arm_qpos.append(np.array([m.jnt_qposadr[j] for j in jids]))
            self.arm_dofs.append(np.array([m.jnt_dofadr[j] for j in jids]))
            self.arm_actuators.append(
                np.array([m.actuator(f"{prefix}{n}_motor").id for n in robot.joint_names])
            )
        free = m.joint("object_free").id
        self.object_qpos = int(m.jnt_qposadr[free])
        self.object_dofs = np.arange(m.jnt_dofadr[free], m.jnt_dofadr[free] + 6)
        self.object_body = m.body(OBJECT_BODY).id
        self.weld_ids = [m.equality(f"{p}grasp").id for p in self.prefixes]
        self.pad_geoms = [
            m.geom(pad_geom_name(p)).id if pad is not None else -1
            for p, pad in zip(self.prefixes, self.pads, strict=True)
        ]
        self.object_geom = m.geom(OBJECT_GEOM).id
        self.fixture_id = m.equality(FIXTURE).id if self.has_contacts else -1
        if m.nu != sum(r.nv for r in self.arms):
            raise ModelMismatchError(
                f"MuJoCo has {m.nu} actuators for {sum(r.nv for r in self.arms)} joints."
            )

    # -- state ----------------------------------------------------------------------------

    def set_arm_state(self, i: int, q: npt.ArrayLike, qd: npt.ArrayLike | None = None) -> None:
        self.data.qpos[self.arm_qpos[i]] = q
        self.data.qvel[self.arm_dofs[i]] = 0.0 if qd is None else qd

    def arm_state(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions [rad] and velocities [rad/s] of arm ``i`` (copies)."""
        return self.data.qpos[self.arm_qpos[i]].copy(), self.data.qvel[self.arm_dofs[i]].copy()

    def set_object_pose(self, pose: pin.SE3, twist: npt.ArrayLike | None = None) -> None:
        """Place the object frame; ``twist`` = [v of the frame origin; omega], world axes."""
        a = self.object_qpos
        self.data.qpos[a : a + 3] = pose.translation
        self.data.qpos[a + 3 : a + 7] = _quat_wxyz(pose.rotation)
        if twist is None:
            self.data.qvel[self.object_dofs] = 0.0
        else:
            twist = np.asarray(twist, dtype=float)
            self.data.qvel[self.object_dofs[:3]] = twist[:3]
            self.data.qvel[self.object_dofs[3:]] = pose.rotation.T @ twist[3:]  # MuJoCo: body axes

    def object_pose(self) -> pin.SE3:
        """Placement of the object frame in the world."""
        a = self.object_qpos
        w, x, y, z = self.data.qpos[a + 3 : a + 7]
        return pin.SE3(
            pin.Quaternion(w, x, y, z).normalized().matrix(), self.data.qpos[a : a + 3].copy()
        )

    def object_twist(self) -> np.ndarray:
        """[v of the object frame origin [m/s]; omega [rad/s]], world axes."""
        v = self.data.qvel[self.object_dofs]
        R = self.object_pose().rotation
        return np.concatenate([v[:3], R @ v[3:]])

    def set_torques(self, torques: Sequence[npt.ArrayLike]) -> None:
        for ids, tau in zip(self.arm_actuators, torques, strict=True):
            self.data.ctrl[ids] = tau

    # -- measurements -----------------------------------------------------------------------

    def grasp_wrenches(self, at: str = "grasp") -> np.ndarray:
        """Wrench each weld applies to the object, (N, 6) [N; N m], world-aligned axes.

        Computed from the constraint forces of the last ``mj_forward``/``mj_step``: the
        generalized force ``J_efc^T f_efc`` of each weld's rows, on the object's free joint
        (force in world axes, torque in body axes about the body origin), rotated to world axes.

        Args:
            at: ``"grasp"``: moments about each grasp point (hand frame origin);
                ``"object"``: moments about the object frame origin.
        """
        d, m = self.data, self.model
        rows_all = np.flatnonzero(d.efc_type[: d.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY)
        R = self.object_pose().rotation
        origin = self.object_pose().translation
        out = np.zeros((len(self.weld_ids), 6))
        J = d.efc_J.reshape(-1, m.nv) if d.nefc else np.zeros((0, m.nv))
        for k, eq in enumerate(self.weld_ids):
            if self.pads[k] is not None:
                continue
            rows = rows_all[d.efc_id[rows_all] == eq]
            if rows.size == 0:
                continue
            gen = J[rows][:, self.object_dofs].T @ d.efc_force[rows]
            out[k, :3] = gen[:3]
            out[k, 3:] = R @ gen[3:]
        if at not in ("grasp", "object"):
            raise ValueError(f"'at' must be 'grasp' or 'object', got {at!r}.")
        points = self.grasp_points()
        for k, p in enumerate(points):
            if self.pads[k] is None:
                out[k, 3:] += cross(origin - p, out[k, :3])
            else:
                out[k] = self.pad_contacts(k).wrench  # about the pad centre = grasp point
            if at == "object":
                out[k, 3:] += cross(p - origin, out[k, :3])
        return out

    def pad_contacts(self, i: int) -> PadContacts:
        """The contacts of arm ``i``'s pad with the object (last step); arm ``i`` must hold
        the object by a pad."""
        if self.pads[i] is None:
            raise ValueError(f"arm {i} holds the object by a weld, not a pad.")
        return read_pad_contacts(
            self.model, self.data, self.pad_geoms[i], self.object_geom, self.grasp_points()[i]
        )

    def set_fixture(self, active: bool) -> None:
        """Hold (or release) the object in its current pose by a weld to the world."""
        if self.fixture_id < 0:
            raise ValueError("the scene has no fixture: no grasp is a pad.")
        if active:
            # relpose of the world in the object at the current pose.
            pose = self.object_pose().inverse()
            self.model.eq_data[self.fixture_id, 3:6] = pose.translation
            self.model.eq_data[self.fixture_id, 6:10] = _quat_wxyz(pose.rotation)
        self.data.eq_active[self.fixture_id] = int(active)

    def grasp_points(self) -> np.ndarray:
        """World positions of the hand frames as seen by MuJoCo, (N, 3) [m]."""
        pts = np.empty((len(self.arms), 3))
        for k, (robot, prefix) in enumerate(zip(self.arms, self.prefixes, strict=True)):
            body = self.model.body(prefix + self._hand_body_name(robot)).id
            off = self._hand_offset(robot)
            pts[k] = self.data.xpos[body] + self.data.xmat[body].reshape(3, 3) @ off.translation
        return pts

    def weld_violation(self) -> float:
        """Largest weld position/orientation residual of the last step [m or rad]."""
        d = self.data
        rows = np.flatnonzero(d.efc_type[: d.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY)
        return float(np.max(np.abs(d.efc_pos[rows]))) if rows.size else 0.0

    def forward(self) -> None:
        mujoco.mj_forward(self.model, self.data)

    def step(self) -> None:
        mujoco.mj_step(self.model, self.data)

    @property
    def time(self) -> float:
        return float(self.data.time)
