"""Pinocchio's constrained dynamics of a whole team: an independent reference for tests.

One Pinocchio model holds the object (free flyer) and every arm; each grasp is a 6-D
rigid constraint between the hand frame and the object. ``pin.constraintDynamics`` solves
the KKT system of that model, so it knows nothing of Khatib's operational-space terms.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from coop_qp.arms.robot import Robot
from coop_qp.models.rigid_object import RigidObject


@dataclass
class TeamModel:
    model: pin.Model
    data: pin.Data
    constraints: pin.StdVec_RigidConstraintModel
    datas: pin.StdVec_RigidConstraintData
    arm_dofs: list[slice]


def build_team_model(arms: list[Robot], obj: RigidObject, grasps: list[pin.SE3]) -> TeamModel:
    model = pin.Model()
    jid = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "object")
    model.appendBodyToJoint(jid, pin.Inertia(obj.mass, obj.com, obj.inertia), pin.SE3.Identity())
    dofs = []
    for k, robot in enumerate(arms):
        m = pin.Model(robot.model)
        for f in m.frames:
            if f.name != "universe":
                f.name = f"arm{k}/{f.name}"
        for i in range(1, m.njoints):
            m.names[i] = f"arm{k}/{m.names[i]}"
        start = model.nv
        model = pin.appendModel(model, m, 0, pin.SE3.Identity())
        dofs.append(slice(start, start + robot.nv))
    constraints = pin.StdVec_RigidConstraintModel()
    for k, (robot, grasp) in enumerate(zip(arms, grasps, strict=True)):
        f = model.frames[model.getFrameId(f"arm{k}/{robot.definition.end_effector}")]
        constraints.append(
            pin.RigidConstraintModel(
                pin.ContactType.CONTACT_6D,
                model,
                f.parentJoint,
                f.placement,
                jid,
                grasp,
                pin.ReferenceFrame.LOCAL,
            )
        )
    datas = pin.StdVec_RigidConstraintData()
    for c in constraints:
        datas.append(c.createData())
    data = model.createData()
    pin.initConstraintDynamics(model, data, constraints, datas)
    return TeamModel(model, data, constraints, datas, dofs)


def object_acceleration(
    tm: TeamModel,
    object_pose: pin.SE3,
    object_twist: np.ndarray,
    q: list[np.ndarray],
    qd: list[np.ndarray],
    tau: list[np.ndarray],
    point: np.ndarray,
) -> np.ndarray:
    """Classical acceleration [a_point; omega_dot] (world axes) of an object-frame point.

    ``object_twist`` = [v of the object frame origin; omega], world axes.
    """
    R = object_pose.rotation
    v_loc, w_loc = R.T @ object_twist[:3], R.T @ object_twist[3:]
    quat = pin.Quaternion(R)
    qfull = np.concatenate([object_pose.translation, [quat.x, quat.y, quat.z, quat.w], *q])
    vfull = np.concatenate([v_loc, w_loc, *qd])
    taufull = np.concatenate([np.zeros(6), *tau])
    settings = pin.ProximalSettings(1e-14, 1e-12, 200)
    ddq = pin.constraintDynamics(
        tm.model, tm.data, qfull, vfull, taufull, tm.constraints, tm.datas, settings
    )
    a_loc, dw_loc = ddq[:3], ddq[3:6]
    # Spatial (body) acceleration -> classical acceleration of the point.
    a_origin = a_loc + np.cross(w_loc, v_loc)
    a_point = a_origin + np.cross(dw_loc, point) + np.cross(w_loc, np.cross(w_loc, point))
    return np.concatenate([R @ a_point, R @ dw_loc])


def consistent_velocities(
    arms: list[Robot], q: list[np.ndarray], hand_twists: list[np.ndarray], rng: np.random.Generator
) -> list[np.ndarray]:
    """Joint velocities giving each hand its twist, plus a random null-space motion."""
    out = []
    for robot, qi, twist in zip(arms, q, hand_twists, strict=True):
        J = robot.frame_jacobian(qi)
        qd = np.linalg.lstsq(J, twist, rcond=None)[0]
        if robot.is_redundant:
            N = np.eye(robot.nv) - np.linalg.pinv(J) @ J
            qd = qd + N @ rng.normal(0.0, 0.3, robot.nv)
        out.append(qd)
    return out
