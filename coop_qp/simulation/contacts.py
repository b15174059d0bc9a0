"""Friction pads in the MuJoCo scene: the pad geoms, their contact pairs with the object,
and the read-out of the wrench each pad applies to the object.

Choices, and why:

* A pad is a thin box geom on the hand's body, its front face centred on the hand frame
  origin (the grasp point, on the object's face) and normal to the hand's z axis. MuJoCo's
  box-box collider returns contact points over the overlap of the faces (the pad's
  corners when it lies flat inside the face), so the pad transmits exactly the wrenches of
  point contacts spread over its area: the four-corner model of
  :mod:`coop_qp.models.contact`.
* Only pad-object pairs collide: they are explicit contact pairs, and every other geom has
  ``contype = conaffinity = 0`` (the arms' meshes would otherwise touch the object at the
  grasp and each other).
* Cones are elliptic (``mjCONE_ELLIPTIC``): each point contact is Coulomb's circular cone
  of radius ``mu``; the controllers use the inscribed square pyramid ``mu / sqrt(2)``.
* Stiff contacts: ``solref = (2 dt, 1)`` (MuJoCo's stiffest stable time constant, critically
  damped) and ``solimp = (0.95, 0.99, 0.0005)``: about a micrometre of penetration at the
  pads' 20-55 N (MuJoCo's steady penetration is ``r = (1 - d) a0 / (d k)``,
  ``k = 1 / (d_max^2 tc^2)``). Stiffer is worse: with the welds' ``(0.99, 0.999, 0.001)``
  the 0.2 um penetration is smaller than the pad's micro-tilts, corners come and go, and on
  ``heavy_two_panda_pads`` the normal force chattered by up to 65 N from the QP's plan, with
  two ticks of lost contact; with these values it follows the plan to 1.3e-3 N (README,
  "Friction grasps"; ``benchmarks/contact_rest.py``).
* ``noslip_iterations = 10``: MuJoCo's soft friction lets a loaded contact creep; on
  ``two_panda_pads`` the pads crept 0.35 mm on the box over the run (object error 0.40 mm
  against the rigid grasp the controllers assume); the no-slip pass makes friction hard:
  0.15 mm and 0.035 mm. It applies to every friction row of the scene, the joints' dry
  friction included (scenes with pads only).
* The settled start: a temporary weld (the "fixture") holds the object in place while the
  controller presses the pads to their squeeze; it is released and the grasp settles on
  friction alone before the task's clock starts (:func:`coop_qp.simulation.runner.settle`).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import pinocchio as pin

from coop_qp.models.contact import ContactPad

FIXTURE = "fixture"


@dataclass(frozen=True)
class ContactSettings:
    """MuJoCo parameters of the pad-object contacts (module docstring).

    ``timeconst = None`` means two simulation steps.
    """

    timeconst: float | None = None  # [s]
    dampratio: float = 1.0
    solimp: tuple[float, float, float] = (0.95, 0.99, 0.0005)
    noslip_iterations: int = 10


def pad_geom_name(prefix: str) -> str:
    return f"{prefix}pad"


def add_pad(
    spec: mujoco.MjSpec,
    body: mujoco.MjsBody,
    hand_in_body: pin.SE3,
    pad: ContactPad,
    prefix: str,
    object_geom: str,
    timestep: float,
    settings: ContactSettings,
) -> None:
    """Add a pad geom on ``body`` (front face on the hand frame origin) and its contact pair
    with the object."""
    centre = hand_in_body * pin.SE3(np.eye(3), np.array([0.0, 0.0, -0.5 * pad.thickness]))
    q = pin.Quaternion(centre.rotation)
    body.add_geom(
        name=pad_geom_name(prefix),
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[pad.half_x, pad.half_y, 0.5 * pad.thickness],
        pos=centre.translation,
        quat=[q.w, q.x, q.y, q.z],
        rgba=[0.15, 0.15, 0.15, 1.0],
        contype=0,
        conaffinity=0,
        mass=0,
        density=0,
    )
    tc = settings.timeconst if settings.timeconst is not None else 2 * timestep
    spec.add_pair(
        name=f"{prefix}contact",
        geomname1=pad_geom_name(prefix),
        geomname2=object_geom,
        condim=4 if pad.torsional > 0 else 3,
        friction=[pad.friction, pad.friction, pad.torsional, 0.0, 0.0],
        solref=[tc, settings.dampratio],
        solimp=[*settings.solimp, 0.5, 2.0],
    )


@dataclass(frozen=True)
class PadContacts:
    """What MuJoCo reports at one pad after a step.

    Attributes:
        wrench: (6,) the wrench the pad applies to the object [N; N m], world axes, about
            the pad centre (the grasp point).
        points: (K, 3) contact positions [m], world.
        forces: (K, 3) force of each contact on the object [N], world axes.
        penetration: deepest penetration [m] (0 if no contact).
        cone_usage: (K,) how much of MuJoCo's own elliptic cone each contact uses: the
            friction components over their coefficients, ``|(f_t1/mu_1, f_t2/mu_2,
            tau_n/mu_3)| / f_n`` [-] (0: pure push, 1: on the limit, where a contact slides;
            inf without normal force).
    """

    wrench: np.ndarray
    points: np.ndarray
    forces: np.ndarray
    penetration: float
    cone_usage: np.ndarray


def read_pad_contacts(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    pad_geom: int,
    object_geom: int,
    centre: np.ndarray,
) -> PadContacts:
    """The contacts between one pad and the object, from the last ``mj_step``/``mj_forward``.

    ``mj_contactForce`` gives each contact's force in its frame (normal first), the force
    geom1 applies to geom2; the frame's first row is the normal from geom1 to geom2.
    """
    points, forces, torques, usage = [], [], [], []
    depth = 0.0
    f6 = np.zeros(6)
    for k in range(data.ncon):
        c = data.contact[k]
        pair = (int(c.geom1), int(c.geom2))
        if pair not in ((pad_geom, object_geom), (object_geom, pad_geom)):
            continue
        mujoco.mj_contactForce(model, data, k, f6)
        frame = np.asarray(c.frame).reshape(3, 3)
        sign = 1.0 if pair[1] == object_geom else -1.0
        f = sign * (frame.T @ f6[:3])
        points.append(np.array(c.pos))
        forces.append(f)
        torques.append(sign * f6[3] * frame[0])  # torsional friction (condim 4), about n
        usage.append(_cone_usage(f6, np.asarray(c.friction), int(c.dim)))
        depth = max(depth, -float(c.dist))
    wrench = np.zeros(6)
    for p, f, t in zip(points, forces, torques, strict=True):
        wrench[:3] += f
        wrench[3:] += np.cross(p - centre, f) + t
    shape = (len(points), 3)
    return PadContacts(
        wrench,
        np.array(points).reshape(shape),
        np.array(forces).reshape(shape),
        depth,
        np.array(usage, dtype=float),
    )


def _cone_usage(f6: np.ndarray, friction: np.ndarray, dim: int) -> float:
    """``|f_friction / mu| / f_n`` of one contact in its frame (:class:`PadContacts`)."""
    normal = float(f6[0])
    scaled = f6[1:dim] / friction[: dim - 1]
    return float(np.linalg.norm(scaled)) / normal if normal > 0 else float("inf")
