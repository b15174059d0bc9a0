"""One random stream per source of a perturbed run, all from one seed.

``numpy.random.SeedSequence(seed).spawn`` gives one independent child per source, in a fixed
order (:data:`SOURCES`), so a source's draws depend on the seed alone: turning another model
on or off does not change them, and a run is reproduced exactly from (task, strategy, seed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SOURCES: tuple[str, ...] = (
    "belief",  # the controllers' belief about the object
    "link_masses",  # the simulated arms' link masses
    "joint_sensing",  # joint position and velocity noise
    "wrench_sensing",  # wrist force/torque noise
    "jitter",  # the extra delay of each command
    "torque_noise",  # noise of the joint torque loop
    "torque_ripple",  # the ripple's phase per joint
)
"""The sources, in spawn order (append only: a new source must not move the others)."""


@dataclass(frozen=True)
class RandomStreams:
    """One ``numpy.random.Generator`` per source, spawned from ``SeedSequence(seed)``.

    Attributes:
        seed: the run's seed (what the log records: with :data:`SOURCES` it regenerates
            every source's stream).
        generators: the generator of each source, by name.
    """

    seed: int
    generators: dict[str, np.random.Generator]

    @classmethod
    def from_seed(cls, seed: int) -> RandomStreams:
        children = np.random.SeedSequence(seed).spawn(len(SOURCES))
        rngs = {s: np.random.default_rng(c) for s, c in zip(SOURCES, children, strict=True)}
        return cls(seed, rngs)

    def __getitem__(self, source: str) -> np.random.Generator:
        """The generator of ``source`` (one of :data:`SOURCES`)."""
        return self.generators[source]

    def describe(self) -> dict[str, object]:
        """The seed and how each source's generator derives from it (for the run log)."""
        return {
            "seed": self.seed,
            "seed_sequence": "numpy SeedSequence(seed).spawn(n), one child per source",
            "sources": list(SOURCES),
        }
