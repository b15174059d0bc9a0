"""The Pinocchio terms of every arm of a team, stacked and padded for the compiled kernels.

One ``computeAllTerms`` pass per arm and tick, copied into preallocated arrays through
views made once: of the stacked arrays, and of Pinocchio's own ``data.M``, ``nle``, ``g``
and hand placement, which share the memory Pinocchio writes (reading those attributes
anew, or slicing the stacked arrays anew, every tick costs more than the copies).
The fast paths of the augmented-object, adaptive and QP controllers all read their arm
terms from here; the kernels take the stacked arrays (``coop_qp/kernels``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from coop_qp.arms.robot import Robot

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class ArmArrays(NamedTuple):
    """The stacked arm terms as one record for the compiled blocks (:class:`ArmBuffers`'s
    arrays, shared, not copied; shapes there)."""

    dofs: np.ndarray
    M: np.ndarray
    nle: np.ndarray
    g: np.ndarray
    J: np.ndarray
    Jdot: np.ndarray
    twist: np.ndarray
    R: np.ndarray
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    posture: np.ndarray


class ArmBuffers:
    """Stacked, zero-padded arm terms at the hand frames (world-aligned axes).

    Args:
        arms: the team's arms.
        every_twist: fill ``twist`` for every arm (False: arm 0's only, all the QP needs).

    Attributes (N arms, m the most joints of any arm):
        dofs: (N,) int64 joints per arm; ``dofs_list`` the same as a list.
        M: (N, m, m) joint-space inertia [kg m^2].
        nle, g: (N, m) bias (Coriolis, centrifugal, gravity) and gravity torques [N m].
        J: (N, 6, m) hand Jacobians; Jdot: (N, 6) hand classical accelerations at qdd = 0;
            twist: (N, 6) hand twists [m/s; rad/s].
        R, t: (N, 3, 3), (N, 3) hand placements [m].
        q, qd, posture: (N, m) joint positions, velocities, posture targets.
        arrays: all of them as one :class:`ArmArrays` record.
    """

    def __init__(self, arms: Sequence[Robot], every_twist: bool = True) -> None:
        N, m = len(arms), max(a.nv for a in arms)
        self.every_twist = every_twist
        self.dofs_list = [a.nv for a in arms]
        self.dofs = np.array(self.dofs_list, dtype=np.int64)
        self.M = np.zeros((N, m, m))
        self.nle = np.zeros((N, m))
        self.g = np.zeros((N, m))
        self.J = np.zeros((N, 6, m))
        self.Jdot = np.zeros((N, 6))
        self.twist = np.zeros((N, 6))
        self.R = np.zeros((N, 3, 3))
        self.t = np.zeros((N, 3))
        self.q = np.zeros((N, m))
        self.qd = np.zeros((N, m))
        self.posture = np.zeros((N, m))
        self.arrays = ArmArrays(
            self.dofs,
            self.M,
            self.nle,
            self.g,
            self.J,
            self.Jdot,
            self.twist,
            self.R,
            self.t,
            self.q,
            self.qd,
            self.posture,
        )
        self._arms = [
            (a.nv, a.model, a.data, a.ee_frame, a._fill_lower, a.data.M, a.data.nle, a.data.g,
             a.data.oMf[a.ee_frame], self.M[i, : a.nv, : a.nv], self.nle[i, : a.nv],
             self.g[i, : a.nv], self.J[i, :, : a.nv], self.Jdot[i], self.twist[i], self.R[i],
             self.t[i], self.q[i, : a.nv], self.qd[i, : a.nv], self.posture[i, : a.nv])
            for i, a in enumerate(arms)
        ]  # fmt: skip

    def pad(self, values: Sequence[npt.ArrayLike]) -> np.ndarray:
        """Per-arm vectors as one (N, m) array, zero-padded."""
        out = np.zeros(self.q.shape)
        for i, v in enumerate(values):
            v = np.asarray(v, dtype=float)
            out[i, : v.size] = v
        return out

    def load(
        self,
        q: Sequence[npt.ArrayLike],
        qd: Sequence[npt.ArrayLike],
        posture: Sequence[npt.ArrayLike],
    ) -> list[pin.SE3] | None:
        """Fill every array from the joint state ``(q, qd)`` and the posture targets, one
        arm at a time; returns the hand placements (Pinocchio's own, valid until the next
        call: copy one to keep it), or None if the number of arms or a vector's size is
        wrong (nothing is then trusted: the caller runs its reference code, which raises
        the clear error)."""
        if len(q) != len(self._arms) or len(qd) != len(self._arms):
            return None
        hands: list[pin.SE3] = []
        every_twist = self.every_twist
        for arm, qa, qda, target in zip(self._arms, q, qd, posture, strict=True):
            nv, model, data, frame, fill_lower, pin_M, pin_nle, pin_g, pin_hand = arm[:9]
            M, nle, g, J, Jdot, twist, R, t, q_i, qd_i, posture_i = arm[9:]
            qa = np.asarray(qa, dtype=float)
            qda = np.asarray(qda, dtype=float)
            if qa.shape != (nv,) or qda.shape != (nv,):
                return None
            pin.computeAllTerms(model, data, qa, qda)
            pin.updateFramePlacement(model, data, frame)
            M[...] = np.triu(pin_M) + np.triu(pin_M, 1).T if fill_lower else pin_M
            nle[...] = pin_nle
            g[...] = pin_g
            J[...] = pin.getFrameJacobian(model, data, frame, _LWA)
            Jdot[...] = pin.getFrameClassicalAcceleration(model, data, frame, _LWA).vector
            if every_twist or not hands:
                twist[...] = pin.getFrameVelocity(model, data, frame, _LWA).vector
            R[...] = pin_hand.rotation
            t[...] = pin_hand.translation
            q_i[...] = qa
            qd_i[...] = qda
            posture_i[...] = target
            hands.append(pin_hand)
        return hands
