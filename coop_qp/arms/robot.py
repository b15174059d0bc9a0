"""A Pinocchio arm at a base pose, with its end-effector frame and limits.

Dynamics convention (Khatib 1988, eq. 1): ``A(q) qdd + b(q, qd) + g(q) = Gamma``, with
``b`` the Coriolis/centrifugal torques and ``g`` the gravity torques. Jacobians are frame
Jacobians in world-aligned axes (Pinocchio's ``LOCAL_WORLD_ALIGNED``), twists ``[v; omega]``.
The base pose is folded into the model, so every quantity is in world coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from coop_qp.arguments import instance_arg, name_arg
from coop_qp.arms.catalog import RobotDefinition, robot_definition
from coop_qp.arms.packages import load_model
from coop_qp.exceptions import OptionError, RobotDefinitionError, StateError, UnknownFrameError

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits, SI units (rad, rad/s, N m; m, m/s, N for prismatic joints)."""

    torque: np.ndarray
    velocity: np.ndarray
    position_lower: np.ndarray
    position_upper: np.ndarray


@dataclass(frozen=True)
class ArmTerms:
    """Dynamics and kinematics of one arm at one state and one frame (world-aligned axes).

    Attributes:
        A: joint-space inertia [kg m^2], (n, n).
        b: Coriolis and centrifugal torques [N m], (n,).
        g: gravity torques [N m], (n,).
        J: frame Jacobian, (6, n), maps qd to the frame twist [m/s; rad/s].
        Jdot_qd: classical acceleration of the frame at qdd = 0 [m/s^2; rad/s^2], (6,).
        pose: frame placement in the world.
        twist: frame twist [m/s; rad/s], (6,).
        A_inv: inverse of A, (n, n), or None if not computed.
    """

    A: np.ndarray
    b: np.ndarray
    g: np.ndarray
    J: np.ndarray
    Jdot_qd: np.ndarray
    pose: pin.SE3
    twist: np.ndarray
    A_inv: np.ndarray | None = None


def build_arm_model(definition: RobotDefinition, base: pin.SE3) -> pin.Model:
    """The Pinocchio model of an arm with locked joints removed and its base placed in the world."""
    full = load_model(definition)
    if definition.locked_joints:
        q_ref = pin.neutral(full)
        lock_ids = []
        for name, value in definition.locked_joints.items():
            if not full.existJointName(name):
                raise RobotDefinitionError(
                    f"{definition.source}: locked joint {name!r} is not in the URDF; joints: "
                    f"{list(full.names)[1:]}."
                )
            jid = full.getJointId(name)
            q_ref[full.joints[jid].idx_q] = value
            lock_ids.append(jid)
        model = pin.buildReducedModel(full, lock_ids, q_ref)
    else:
        model = full
    # Fold the base pose into everything attached to the universe.
    for jid in range(1, model.njoints):
        if model.parents[jid] == 0:
            model.jointPlacements[jid] = base * model.jointPlacements[jid]
    for frame in model.frames:
        if frame.parentJoint == 0 and frame.name != "universe":
            frame.placement = base * frame.placement
    return model


class Robot:
    """One arm of the team: a Pinocchio model at a base pose.

    Args:
        model_name: a robot definition name (see :func:`coop_qp.arms.catalog.known_robots`),
            or a parsed definition (:func:`coop_qp.arms.catalog.parse_definition`).
        base: base placement in the world; defaults to the identity.
        name: this arm's name in the team (defaults to the definition's name).
    """

    def __init__(
        self,
        model_name: str | RobotDefinition,
        base: pin.SE3 | None = None,
        name: str | None = None,
    ) -> None:
        if isinstance(model_name, RobotDefinition):
            self.definition = model_name
        else:
            if name_arg(model_name, "model_name") is None:
                raise OptionError("model_name", "must be a robot model name, got None.")
            self.definition = robot_definition(model_name)
        instance_arg(base, (pin.SE3, type(None)), "base", "a pinocchio.SE3 or None")
        name_arg(name, "name")
        model_name = self.definition.name
        self.name = name or model_name
        self.base = pin.SE3.Identity() if base is None else base.copy()
        self.model = build_arm_model(self.definition, self.base)
        self.data = self.model.createData()
        self.nq = self.model.nq
        self.nv = self.model.nv
        if self.nq != self.nv:
            odd = [
                f"{self.model.names[j]} ({self.model.joints[j].shortname()})"
                for j in range(1, self.model.njoints)
                if self.model.joints[j].nq != self.model.joints[j].nv
            ]
            raise RobotDefinitionError(
                f"robot {model_name!r}: only arms with one coordinate per joint are supported "
                f"(revolute, continuous, prismatic); joints {odd} have more. A floating or "
                f"planar root joint is not an arm: fix the base with a 'fixed' joint instead."
            )
        self.ee_frame = self.frame_id(self.definition.end_effector)
        same = [f for f in self.model.frames if f.name == self.definition.end_effector]
        if len(same) > 1:
            raise RobotDefinitionError(
                f"{self.definition.source}: field 'end_effector': {len(same)} frames of the URDF "
                f"are named {self.definition.end_effector!r}; name a frame that is unique."
            )
        if self.definition.home.shape != (self.nv,):
            raise RobotDefinitionError(
                f"{self.definition.source}: 'home' has {self.definition.home.size} values, the arm "
                f"has {self.nv} joints: {self.joint_names}."
            )
        self.limits = self._limits()
        self.damping = np.array(self.model.damping, dtype=float)  # [N m s/rad]
        self.friction = np.array(self.model.friction, dtype=float)  # [N m] dry friction
        self._zero = np.zeros(self.nv)
        # Older Pinocchio releases fill only the upper triangle of M: find out once.
        pin.computeAllTerms(self.model, self.data, self.home, self._zero)
        self._fill_lower = not np.allclose(self.data.M, self.data.M.T)

    @property
    def joint_names(self) -> list[str]:
        """Names of the actuated joints, in the order of q."""
        return list(self.model.names)[1:]

    @property
    def is_redundant(self) -> bool:
        """True for arms with more than six joints."""
        return self.nv > 6

    @property
    def home(self) -> np.ndarray:
        """Home posture [rad]."""
        return self.definition.home.copy()

    def key(self) -> tuple[object, ...]:
        """What this arm was built from, as exact values (its definition, base, home, limits,
        damping and dry friction): equal keys make the same arm, bit for bit. The caches of
        a campaign worker (IK solutions, scenes) are keyed by it."""
        d, lim = self.definition, self.limits
        return (
            str(d.source),
            d.name,
            d.urdf,
            d.end_effector,
            repr(sorted(d.locked_joints.items())),
            repr(d.package_dirs),
            repr(sorted(d.xacro_args.items())),
            repr(d.limits),
            d.home.tobytes(),
            np.asarray(self.base.homogeneous).tobytes(),
            *(np.asarray(x).tobytes() for x in (lim.torque, lim.velocity)),
            *(np.asarray(x).tobytes() for x in (lim.position_lower, lim.position_upper)),
            self.damping.tobytes(),
            self.friction.tobytes(),
        )

    def frame_id(self, frame: str) -> int:
        """Pinocchio frame index of ``frame``; raises :class:`UnknownFrameError` listing them."""
        if not self.model.existFrame(frame):
            raise UnknownFrameError(
                frame, self.definition.name, [f.name for f in self.model.frames]
            )
        return self.model.getFrameId(frame)

    def _limits(self) -> JointLimits:
        o = self.definition.limits
        values = {
            "torque": np.array(self.model.effortLimit, dtype=float),
            "velocity": np.array(self.model.velocityLimit, dtype=float),
            "position_lower": np.array(self.model.lowerPositionLimit, dtype=float),
            "position_upper": np.array(self.model.upperPositionLimit, dtype=float),
        }
        for key in values:
            override = getattr(o, key)
            if override is not None:
                if override.shape != (self.nv,):
                    raise RobotDefinitionError(
                        f"{self.definition.source}: limits.{key} needs {self.nv} values, got "
                        f"{override.size}."
                    )
                values[key] = override.copy()
        src = self.definition.source
        if not np.all(np.isfinite(values["torque"]) & (values["torque"] > 0)):
            raise RobotDefinitionError(
                f"robot {self.definition.name!r}: torque limits must be positive and finite, "
                f"got {values['torque']}; set limits.torque in {src}."
            )
        lo, hi = values["position_lower"], values["position_upper"]
        if np.any(np.isnan(lo) | np.isnan(hi)) or np.any(lo > hi):
            bad = [n for n, a, b in zip(self.joint_names, lo, hi, strict=True) if not a <= b]
            raise RobotDefinitionError(
                f"{src}: field 'limits': the position limits of joint(s) {bad} have lower > "
                f"upper (or NaN): lower {lo}, upper {hi}; fix limits.position_lower/upper."
            )
        home = self.definition.home
        outside = [
            n for n, a, b, h in zip(self.joint_names, lo, hi, home, strict=True) if not a <= h <= b
        ]
        if outside:
            raise RobotDefinitionError(
                f"{src}: field 'home': joint(s) {outside} lie outside their position limits "
                f"[{lo}, {hi}] [rad]; give a home posture within them."
            )
        return JointLimits(**values)

    def check_state(self, q: npt.ArrayLike, qd: npt.ArrayLike | None = None) -> None:
        """Raise :class:`StateError` unless q (and qd) have the arm's size and are finite.

        :class:`StateError` is a ``ValueError`` too.
        """
        self._vector("q", q)
        if qd is not None:
            self._vector("qd", qd)

    def _vector(self, label: str, x: npt.ArrayLike) -> np.ndarray:
        """``x`` as a float array of the arm's size, finite; else :class:`StateError`."""
        try:
            arr = np.asarray(x, dtype=float)
        except (TypeError, ValueError):
            raise StateError(
                f"{self.name}: {label} must be {self.nv} finite numbers, got {x!r}."
            ) from None
        if arr.shape != (self.nv,) or not np.all(np.isfinite(arr)):
            raise StateError(f"{self.name}: {label} must be {self.nv} finite values, got {arr!r}.")
        return arr

    def _frame(self, frame: int | None) -> int:
        if frame is None:
            return self.ee_frame
        if isinstance(frame, bool) or not isinstance(frame, int | np.integer):
            raise StateError(f"{self.name}: frame must be a frame index, got {frame!r}.")
        if not 0 <= frame < self.model.nframes:
            raise StateError(
                f"{self.name}: frame index {frame} is out of range [0, {self.model.nframes}); "
                f"use frame_id(name)."
            )
        return int(frame)

    def frame_pose(self, q: npt.ArrayLike, frame: int | None = None) -> pin.SE3:
        """World placement of a frame (default: the end effector).

        Raises:
            StateError: ``q`` is not ``nv`` finite values [rad], or ``frame`` is no index.
        """
        frame = self._frame(frame)
        pin.framesForwardKinematics(self.model, self.data, self._vector("q", q))
        return self.data.oMf[frame].copy()

    def frame_jacobian(self, q: npt.ArrayLike, frame: int | None = None) -> np.ndarray:
        """World-aligned frame Jacobian (6, n) at q."""
        frame = self._frame(frame)
        return pin.computeFrameJacobian(self.model, self.data, self._vector("q", q), frame, _LWA)

    def terms(self, q: npt.ArrayLike, qd: npt.ArrayLike, frame: int | None = None) -> ArmTerms:
        """Inertia, bias and gravity torques, and frame kinematics at (q, qd).

        Raises:
            StateError: ``q`` [rad] or ``qd`` [rad/s] is not ``nv`` finite values.
        """
        frame = self._frame(frame)
        model, data = self.model, self.data
        q = self._vector("q", q)
        qd = self._vector("qd", qd)
        # One pass for M, nle, g, joint Jacobians and the zero-acceleration kinematics.
        pin.computeAllTerms(model, data, q, qd)
        pin.updateFramePlacement(model, data, frame)
        Jdot_qd = pin.getFrameClassicalAcceleration(model, data, frame, _LWA).vector
        twist = pin.getFrameVelocity(model, data, frame, _LWA).vector
        J = pin.getFrameJacobian(model, data, frame, _LWA)
        g = data.g.copy()
        A = data.M.copy()
        if self._fill_lower:
            A = np.triu(A) + np.triu(A, 1).T
        return ArmTerms(
            A=A,
            b=data.nle - g,
            g=g,
            J=J.copy(),
            Jdot_qd=Jdot_qd.copy(),
            pose=data.oMf[frame].copy(),
            twist=twist.copy(),
            A_inv=pin.computeMinverse(model, data, q).copy(),
        )

    def __repr__(self) -> str:
        t = self.base.translation
        return f"Robot({self.definition.name!r}, name={self.name!r}, base_xyz={t.tolist()})"
