"""The simulated arms differ from the model the controllers use: link masses drawn around
the URDF's.

Model: each moving link ``b`` of every arm in the MuJoCo model gets one factor
``f_b = 1 + s e``, ``e ~ N(0, 1)`` (redrawn below 0.1, as
:func:`~coop_qp.simulation.perturbations.beliefs.relative_factor`), from the ``link_masses``
stream, in the order of MuJoCo's bodies; its mass and its principal inertias are multiplied
by ``f_b`` (a link of the same shape and centre of mass, denser or lighter: the inertia
stays physically consistent). The Pinocchio models, which the controllers use, are not
touched. The object is not a link (its belief has its own errors).

MuJoCo's derived subtree masses are recomputed; its constraint regularizer weights
(``body_invweight0``, set at compile time and capped by the scene) are kept, so the welds'
softness is the nominal one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coop_qp.simulation.mujoco_scene import Scene
from coop_qp.simulation.perturbations.beliefs import relative_factor


@dataclass(frozen=True)
class LinkMassScaling:
    """The drawn factor of every moving arm link.

    Attributes:
        bodies: MuJoCo body names (prefixed ``arm<i>/``), in body order.
        factors: (n,) the factor of each body's mass and inertia.
    """

    bodies: tuple[str, ...]
    factors: np.ndarray

    @classmethod
    def draw(cls, scene: Scene, std: float, rng: np.random.Generator) -> LinkMassScaling:
        """One factor per moving arm body with a positive mass, in body order."""
        m = scene.model
        names = []
        for b in range(m.nbody):
            name = m.body(b).name
            moving = m.body_weldid[b] != 0  # not welded to the world (a base link)
            if any(name.startswith(p) for p in scene.prefixes) and moving and m.body_mass[b] > 0:
                names.append(name)
        factors = np.array([relative_factor(rng, std) for _ in names])
        return cls(tuple(names), factors)

    def apply(self, scene: Scene) -> None:
        """Scale the bodies' masses and inertias in ``scene.model`` (once, before the run)."""
        m = scene.model
        for name, f in zip(self.bodies, self.factors, strict=True):
            b = m.body(name).id
            m.body_mass[b] *= f
            m.body_inertia[b] *= f
        subtree = m.body_mass.copy()
        for b in range(m.nbody - 1, 0, -1):  # children come after their parents
            subtree[m.body_parentid[b]] += subtree[b]
        m.body_subtreemass[:] = subtree

    def to_dict(self) -> dict[str, float]:
        """Factor by body name (for the run log)."""
        return {n: float(f) for n, f in zip(self.bodies, self.factors, strict=True)}
