"""The controllers' belief about the object, drawn around the task's nominal one.

Model (every draw from the ``belief`` stream, :mod:`~coop_qp.simulation.perturbations.seeds`):

* mass ``m' = m (1 + s_m e)``, ``e ~ N(0, 1)``, redrawn while ``m' < 0.1 m`` (``s_m <= 0.3``:
  the truncation moves the std by under 0.5 %);
* centre of mass ``c' = c + s_c e3`` [m], object frame, ``e3 ~ N(0, I3)``, redrawn until it lies
  inside the box;
* inertia about the believed centre of mass: the nominal one scaled with the mass (a body of
  that mass and shape, as ``[belief]`` does for an unset inertia), then each principal moment
  times ``(1 + s_I e)`` in the nominal principal axes, redrawn until the moments satisfy the
  strict triangle inequality (the pseudo-inertia is then positive definite: a rigid body has
  them). The redraws narrow the spread of a body near the inequality's bound: for the flat
  2 kg box of the shipped tasks (0.2 x 0.3 x 0.15 m) a 10 % error keeps its std (under 1 %
  redrawn), a 20 % one draws the largest moment with a std of about 18 %.

The nominal belief is the task's ``[belief]`` (the truth where the task gives none); a model
error of zero keeps that field exactly.
"""

from __future__ import annotations

import numpy as np

from coop_qp.models.rigid_object import InertialParameters
from coop_qp.scenario.perturbations import Perturbations

MIN_FACTOR = 0.1  # a relative draw below this is redrawn (a body keeps a tenth of its mass)
MAX_TRIES = 10_000


def relative_factor(rng: np.random.Generator, std: float) -> float:
    """``1 + std e``, ``e ~ N(0, 1)``, redrawn while below :data:`MIN_FACTOR`."""
    if std == 0:
        return 1.0
    for _ in range(MAX_TRIES):
        f = 1.0 + std * float(rng.standard_normal())
        if f >= MIN_FACTOR:
            return f
    raise RuntimeError(f"no factor above {MIN_FACTOR} in {MAX_TRIES} draws of std {std}")


def pseudo_inertia(p: InertialParameters) -> np.ndarray:
    """The 4x4 pseudo-inertia ``[[Sigma, m c], [m c^T, m]]`` about the object frame origin,
    ``Sigma = tr(I_o)/2 1 - I_o`` (Wensing et al. 2017): positive definite iff the parameters
    are those of a rigid body with a positive density."""
    c = p.com
    I_o = p.inertia + p.mass * (np.dot(c, c) * np.eye(3) - np.outer(c, c))
    J = np.zeros((4, 4))
    J[:3, :3] = 0.5 * np.trace(I_o) * np.eye(3) - I_o
    J[:3, 3] = J[3, :3] = p.mass * c
    J[3, 3] = p.mass
    return J


def draw_belief(
    nominal: InertialParameters,
    size: np.ndarray,
    params: Perturbations,
    rng: np.random.Generator,
) -> InertialParameters:
    """A belief drawn around ``nominal`` (module docstring).

    Args:
        nominal: the task's belief (mass [kg], centre of mass [m] and inertia about it
            [kg m^2], object frame).
        size: (3,) the box's edge lengths [m]; a drawn centre of mass lies inside it.
        params: ``object_mass_error``, ``object_com_error_m``, ``object_inertia_error``.
        rng: the ``belief`` stream.
    """
    half = np.asarray(size, dtype=float) / 2
    mass = nominal.mass * relative_factor(rng, params.object_mass_error)
    com = nominal.com.copy()
    if params.object_com_error_m > 0:
        for _ in range(MAX_TRIES):
            com = nominal.com + params.object_com_error_m * rng.standard_normal(3)
            if np.all(np.abs(com) < half):
                break
        else:
            raise RuntimeError("no centre of mass inside the box in 10,000 draws")
    inertia = nominal.inertia * (mass / nominal.mass)
    if params.object_inertia_error > 0:
        moments, axes = np.linalg.eigh(inertia)
        for _ in range(MAX_TRIES):
            drawn = moments * np.array(
                [relative_factor(rng, params.object_inertia_error) for _ in range(3)]
            )
            s = np.sort(drawn)
            if s[0] + s[1] > s[2] * (1 + 1e-9):
                break
        else:
            raise RuntimeError("no inertia within the triangle inequality in 10,000 draws")
        inertia = axes @ np.diag(drawn) @ axes.T
        inertia = 0.5 * (inertia + inertia.T)
    return InertialParameters(mass, com, inertia)
