"""Closed-chain dynamics of two arms holding one object, in arm 1's coordinates (section 3).

The independent coordinates are the pose of hand 1; velocities are its twist
``zd_1 = nu_1 = [v_1; w]`` [m/s; rad/s] at grasp point 1, world-aligned axes (NOTES.md: no
Euler angles, so the paper's ``E(x)`` is the identity). Rigid grasps give every hand's
twist from ``nu_1`` (eqs. 3.5-3.7):

    ``nu_i = T_i nu_1``,  ``T_i = W_i^T W_1^-T = [[I, -[r_i x]], [0, I]]``,  ``r_i = p_i - p_1``,
    ``a_i = T_i a_1 + Tdot_i nu_1``,  ``Tdot_i nu_1 = [w x (w x r_i); 0]``.

``T_i`` depends only on the grasp points, not on the centre of mass (as the paper says), but
it is *not* constant: ``r_i`` turns with the object, so ``Tdot_i != 0`` (erratum to the text
after eq. 3.7; it is constant in object axes only). Each hand ``i`` obeys its operational
dynamics (Khatib 1988, eq. 41-45; the paper's eq. 3.2, with gravity)
``Lambda_i a_i + mu_i + p_i = u_i - F_c,i`` for joint torques ``J_i^T u_i`` (plus, for a
redundant arm, any torque in the dynamically consistent null space), where ``F_c,i`` is the
wrench hand ``i`` applies to the object. The object, at grasp point 1, obeys
``Lambda_o a_1 + mu_o + p_o = sum_i T_i^T F_c,i`` (``T_i^T = W_1^-1 W_i``). Eliminating the
grasp wrenches (premultiplying by ``T^T``, eq. 4.1):

    ``H a_1 + n = v``,  ``H = sum_i T_i^T Lambda_i T_i + Lambda_o``,
    ``n = sum_i T_i^T (Lambda_i Tdot_i nu_1 + mu_i + p_i) + mu_o + p_o``,  ``v = sum_i T_i^T u_i``,

``n = N zd_1 + gravity`` (the paper's eqs. 3.1-3.4 leave gravity out). Tested against MuJoCo.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from coop_qp.arms.operational import EffectorTerms
from coop_qp.models.rigid_object import InertialParameters, object_terms
from coop_qp.spatial import cross, twist_shift


@dataclass(frozen=True)
class ClosedChainTerms:
    """``H a_1 + n = v`` at grasp point 1, world axes.

    Attributes:
        H: (6, 6) inertia of arms and object seen at hand 1 [kg, kg m, kg m^2].
        n: (6,) Coriolis, centrifugal and gravity wrench [N; N m].
        T: per hand (6, 6) twist map ``nu_i = T_i nu_1``.
        Tdot_nu: per hand (6,) ``Tdot_i nu_1`` [m/s^2; rad/s^2].
    """

    H: np.ndarray
    n: np.ndarray
    T: tuple[np.ndarray, ...]
    Tdot_nu: tuple[np.ndarray, ...]

    def generalized_force(self, wrenches: Sequence[np.ndarray]) -> np.ndarray:
        """``v = sum_i T_i^T u_i`` (6,) for per-hand wrenches ``u_i`` about their grasp points."""
        return sum((T.T @ u for T, u in zip(self.T, wrenches, strict=True)), np.zeros(6))

    def acceleration(self, wrenches: Sequence[np.ndarray]) -> np.ndarray:
        """Hand 1's classical acceleration ``a_1 = H^-1 (v - n)`` [m/s^2; rad/s^2]."""
        return np.linalg.solve(self.H, self.generalized_force(wrenches) - self.n)


def hand_maps(
    grasp_points: np.ndarray, omega: np.ndarray
) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
    """Per hand ``T_i`` (6, 6) and ``Tdot_i nu_1`` (6,) for grasp points (N, 3) [m] and the
    object's angular velocity ``omega`` [rad/s], world."""
    Ts, Tds = [], []
    for p in grasp_points:
        r = p - grasp_points[0]
        Ts.append(twist_shift(r))
        Tds.append(np.concatenate([cross(omega, cross(omega, r)), np.zeros(3)]))
    return tuple(Ts), tuple(Tds)


def closed_chain_terms(
    hands: Sequence[EffectorTerms],
    inertial: InertialParameters,
    object_pose: pin.SE3,
) -> ClosedChainTerms:
    """``H``, ``n`` and ``T`` of the closed chain (module docstring).

    Args:
        hands: per arm, the operational terms at its own grasp point (hand frame origin).
        inertial: the object's inertial parameters (true or believed), object frame.
        object_pose: the object frame's placement, world.
    """
    points = np.array([h.arm.pose.translation for h in hands])
    omega = hands[0].arm.twist[3:]
    T, Tdot_nu = hand_maps(points, omega)
    p_1_obj = object_pose.actInv(points[0])
    load = object_terms(inertial, object_pose, omega, p_1_obj)
    H = load.Lambda.copy()
    n = load.mu + load.p
    for h, Ti, Tdi in zip(hands, T, Tdot_nu, strict=True):
        H += Ti.T @ h.Lambda @ Ti
        n += Ti.T @ (h.Lambda @ Tdi + h.mu + h.p)
    return ClosedChainTerms(H=H, n=n, T=T, Tdot_nu=Tdot_nu)


class OperationalInertiaRate:
    """``dLambda/dt`` of one arm's hand (6, 6), analytic, for the Slotine-Li arm term.

    ``Lambda = (J A^-1 J^T)^-1``, so ``dLambda/dt = -Lambda (Jdot A^-1 J^T + J A^-1 Jdot^T
    - J A^-1 Adot A^-1 J^T) Lambda`` with ``Adot = C + C^T`` (Pinocchio's Coriolis matrix
    ``C``, ``Adot - 2C`` skew) and ``Jdot`` the world-aligned frame Jacobian's time derivative.
    Owns a Pinocchio ``Data`` so that it leaves the robot's own cache alone.
    """

    def __init__(self, model: pin.Model, frame: int) -> None:
        self.model = model
        self.data = model.createData()
        self.frame = frame

    def __call__(self, q: np.ndarray, qd: np.ndarray, hand: EffectorTerms) -> np.ndarray:
        model, data = self.model, self.data
        C = pin.computeCoriolisMatrix(model, data, q, qd)
        pin.computeJointJacobiansTimeVariation(model, data, q, qd)
        pin.updateFramePlacement(model, data, self.frame)
        Jdot = pin.getFrameJacobianTimeVariation(
            model, data, self.frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        J, A_inv, L = hand.arm.J, hand.A_inv, hand.Lambda
        A_inv_Jt = A_inv @ J.T
        X = Jdot @ A_inv_Jt
        rate_inv = X + X.T - A_inv_Jt.T @ (C + C.T) @ A_inv_Jt
        return -L @ rate_inv @ L
