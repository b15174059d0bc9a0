"""The carried object: a rigid box with mass, centre of mass and inertia.

Its dynamics at an operational point O (Khatib 1988, eqs. 17-20, in velocity form with
world-aligned axes, see NOTES.md): ``Lambda_l a + mu_l + p_l = F`` where ``a`` is the classical
acceleration ``[a_O; omega_dot]`` of O and ``F`` the total wrench applied to the object at O.
The formula is written once, as the block :func:`object_dynamics`; :func:`object_terms` is its
readable API and the controllers' compiled ticks call the same block.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from coop_qp.kernels import jit
from coop_qp.kernels.linalg import cross, mm, mv, skew

GRAVITY = np.array([0.0, 0.0, -9.81])  # [m/s^2], world frame; MuJoCo and Pinocchio default
GRAVITY.setflags(write=False)


def box_inertia(mass: float, size: npt.ArrayLike) -> np.ndarray:
    """Inertia [kg m^2] of a solid box of full edge lengths ``size`` [m] about its centre."""
    a, b, c = np.asarray(size, dtype=float)
    return mass / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])


@dataclass(frozen=True)
class InertialParameters:
    """Mass [kg], centre of mass [m] and inertia about the centre of mass [kg m^2], object frame."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray

    def __post_init__(self) -> None:
        com = np.array(self.com, dtype=float)
        inertia = np.array(self.inertia, dtype=float)
        if not np.isfinite(self.mass) or self.mass <= 0:
            raise ValueError(f"mass must be positive and finite, got {self.mass!r} kg.")
        if com.shape != (3,) or not np.all(np.isfinite(com)):
            raise ValueError(f"com must be 3 finite values [m], got {self.com!r}.")
        if inertia.shape != (3, 3) or not np.allclose(inertia, inertia.T, atol=1e-12):
            raise ValueError(f"inertia must be a symmetric 3x3 matrix [kg m^2], got {inertia!r}.")
        eig = np.linalg.eigvalsh(inertia)
        if eig[0] <= 0:
            raise ValueError(
                f"inertia must be positive definite, its eigenvalues are {eig} kg m^2."
            )
        if eig[0] + eig[1] < eig[2] * (1 - 1e-9):
            raise ValueError(
                f"inertia violates the triangle inequality (eigenvalues {eig} kg m^2): no rigid "
                f"body has it."
            )
        object.__setattr__(self, "com", com)
        object.__setattr__(self, "inertia", inertia)

    def as_vector(self) -> np.ndarray:
        """The standard 10 parameters ``[m, m c, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]`` about the
        object origin (Pinocchio's ``Inertia.toDynamicParameters`` order)."""
        return pin.Inertia(self.mass, self.com, self.inertia).toDynamicParameters()


@dataclass(frozen=True)
class RigidObject:
    """A box-shaped object.

    Attributes:
        size: full edge lengths [m] along the object frame axes.
        inertial: mass, centre of mass and inertia, object frame.
    """

    size: np.ndarray
    inertial: InertialParameters

    @classmethod
    def box(
        cls,
        mass: float,
        size: npt.ArrayLike,
        com: npt.ArrayLike = (0.0, 0.0, 0.0),
        inertia: npt.ArrayLike | None = None,
    ) -> RigidObject:
        """A box; ``inertia`` defaults to the solid box's about its centre of mass."""
        size = np.array(size, dtype=float)
        if size.shape != (3,) or np.any(size <= 0):
            raise ValueError(f"size must be 3 positive edge lengths [m], got {size!r}.")
        inertia = box_inertia(mass, size) if inertia is None else np.asarray(inertia, dtype=float)
        return cls(size=size, inertial=InertialParameters(float(mass), np.asarray(com), inertia))

    @property
    def mass(self) -> float:
        return self.inertial.mass

    @property
    def com(self) -> np.ndarray:
        return self.inertial.com

    @property
    def inertia(self) -> np.ndarray:
        return self.inertial.inertia


@dataclass(frozen=True)
class OperationalTerms:
    """``Lambda a + mu + p = F`` at one operational point, world-aligned axes.

    Attributes:
        Lambda: operational inertia (6, 6) [kg, kg m, kg m^2].
        mu: Coriolis/centrifugal wrench (6,) [N; N m].
        p: gravity wrench (6,) [N; N m].
    """

    Lambda: np.ndarray
    mu: np.ndarray
    p: np.ndarray


@jit
def object_dynamics(
    mass: float,
    com: np.ndarray,
    inertia: np.ndarray,
    R: np.ndarray,
    omega: np.ndarray,
    point: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(Lambda_l, mu_l, p_l)`` (6, 6), (6,), (6,) of the object at ``point`` (object frame
    [m]): ``mass`` [kg], ``com`` (3,) [m] and ``inertia`` (3, 3) [kg m^2] about the centre of
    mass in the object frame, ``R`` (3, 3) the object's rotation, ``omega`` (3,) its angular
    velocity [rad/s] (world axes); gravity :data:`GRAVITY`."""
    I_w = mm(mm(R, inertia), R.T)
    c = mv(R, com - point)  # from the operational point to the centre of mass, world
    C = skew(c)
    Lambda = np.empty((6, 6))
    Lambda[0:3, 0:3] = mass * np.eye(3)
    Lambda[0:3, 3:6] = -mass * C
    Lambda[3:6, 0:3] = mass * C
    Lambda[3:6, 3:6] = I_w - mass * mm(C, C)
    centripetal = mass * cross(omega, cross(omega, c))
    mu = np.empty(6)
    mu[0:3] = centripetal
    mu[3:6] = cross(omega, mv(I_w, omega)) + cross(c, centripetal)
    weight = mass * GRAVITY
    p = np.empty(6)
    p[0:3] = -weight
    p[3:6] = -cross(c, weight)
    return Lambda, mu, p


def object_terms(
    inertial: InertialParameters,
    pose: pin.SE3,
    omega: npt.ArrayLike,
    point: npt.ArrayLike | None = None,
) -> OperationalTerms:
    """Operational dynamics of the object at a point (default: its centre of mass), by
    :func:`object_dynamics`.

    Args:
        inertial: the object's (or the believed) inertial parameters.
        pose: the object frame's placement in the world.
        omega: the object's angular velocity [rad/s], world axes.
        point: the operational point in the object frame [m]; default the centre of mass.

    Returns:
        Terms with ``a = [a_O; omega_dot]`` the classical acceleration of the point.
    """
    point = inertial.com if point is None else np.asarray(point, dtype=float)
    Lambda, mu, p = object_dynamics(
        float(inertial.mass),
        inertial.com,
        inertial.inertia,
        np.ascontiguousarray(pose.rotation),
        np.asarray(omega, dtype=float),
        point,
    )
    return OperationalTerms(Lambda=Lambda, mu=mu, p=p)
