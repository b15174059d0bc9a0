"""The runner's per-step measurements, compiled: weld wrenches, grasp points and the
divergence checks, in one pass over MuJoCo's arrays.

The same equations as :meth:`coop_qp.simulation.mujoco_scene.Scene.grasp_wrenches`
(``J_efc^T f_efc`` of each weld's rows on the object's free joint, torque rotated to world
axes and moved to the grasp point), :meth:`~coop_qp.simulation.mujoco_scene.Scene.grasp_points`
and the runner's checks; the tests compare every output with those to 1e-12. The internal
part of these wrenches is split by :func:`coop_qp.models.grasp.internal_wrenches`, the one
split of the package. Dense constraint Jacobians only (the scene builder sets
``mjJAC_DENSE``).
"""

from __future__ import annotations

import numpy as np

from coop_qp.kernels import jit


@jit
def step_readout(
    nefc: int,
    efc_type: np.ndarray,
    efc_id: np.ndarray,
    efc_J: np.ndarray,
    efc_force: np.ndarray,
    efc_pos: np.ndarray,
    nv: int,
    equality_type: int,
    weld_slot: np.ndarray,
    obj_dof: int,
    obj_qpos: int,
    qpos: np.ndarray,
    qvel: np.ndarray,
    xpos: np.ndarray,
    xmat: np.ndarray,
    hand_body: np.ndarray,
    hand_offset: np.ndarray,
    arm_dofs: np.ndarray,
    wrenches: np.ndarray,
    points: np.ndarray,
) -> tuple[bool, bool, float, float]:
    """Fill ``wrenches`` (N, 6) (moments about the grasp points) and ``points`` (N, 3);
    return (wrenches finite, state finite, largest arm joint speed [rad/s], largest weld
    residual [m or rad]).

    ``weld_slot`` (neq,): the grasp index of each equality constraint, -1 for the others.
    ``hand_body`` (N,), ``hand_offset`` (N, 3): each hand frame's MuJoCo body and its
    origin in that body's frame [m]. ``arm_dofs``: every arm joint's dof address.
    """
    n = weld_slot.shape[0]
    N = points.shape[0]
    gen = np.zeros((N, 6))
    violation = 0.0
    for r in range(nefc):
        if efc_type[r] != equality_type:
            continue
        a = abs(efc_pos[r])
        if a > violation or a != a:
            violation = a
        e = efc_id[r]
        if e < 0 or e >= n:
            continue
        k = weld_slot[e]
        if k < 0:
            continue
        f = efc_force[r]
        base = r * nv + obj_dof
        for j in range(6):
            gen[k, j] += efc_J[base + j] * f
    # The object's rotation from its (normalized) quaternion, as pin.Quaternion.normalized().
    w, x, y, z = qpos[obj_qpos + 3], qpos[obj_qpos + 4], qpos[obj_qpos + 5], qpos[obj_qpos + 6]
    s = np.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / s, x / s, y / s, z / s
    R = np.empty((3, 3))
    R[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    R[0, 1] = 2.0 * (x * y - z * w)
    R[0, 2] = 2.0 * (x * z + y * w)
    R[1, 0] = 2.0 * (x * y + z * w)
    R[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    R[1, 2] = 2.0 * (y * z - x * w)
    R[2, 0] = 2.0 * (x * z - y * w)
    R[2, 1] = 2.0 * (y * z + x * w)
    R[2, 2] = 1.0 - 2.0 * (x * x + y * y)
    ox, oy, oz = qpos[obj_qpos], qpos[obj_qpos + 1], qpos[obj_qpos + 2]
    finite_w = True
    for k in range(N):
        b = hand_body[k]
        for i in range(3):
            points[k, i] = (
                xpos[b, i]
                + xmat[b, 3 * i] * hand_offset[k, 0]
                + xmat[b, 3 * i + 1] * hand_offset[k, 1]
                + xmat[b, 3 * i + 2] * hand_offset[k, 2]
            )
        fx, fy, fz = gen[k, 0], gen[k, 1], gen[k, 2]
        wrenches[k, 0], wrenches[k, 1], wrenches[k, 2] = fx, fy, fz
        rx, ry, rz = ox - points[k, 0], oy - points[k, 1], oz - points[k, 2]
        for i in range(3):
            wrenches[k, 3 + i] = R[i, 0] * gen[k, 3] + R[i, 1] * gen[k, 4] + R[i, 2] * gen[k, 5]
        wrenches[k, 3] += ry * fz - rz * fy
        wrenches[k, 4] += rz * fx - rx * fz
        wrenches[k, 5] += rx * fy - ry * fx
        for j in range(6):
            if not np.isfinite(wrenches[k, j]):
                finite_w = False

    finite_s = True
    for i in range(qpos.shape[0]):
        if not np.isfinite(qpos[i]):
            finite_s = False
    for i in range(qvel.shape[0]):
        if not np.isfinite(qvel[i]):
            finite_s = False
    speed = 0.0
    for i in range(arm_dofs.shape[0]):
        a = abs(qvel[arm_dofs[i]])
        if a > speed or a != a:
            speed = a
    return finite_w, finite_s, speed, violation
