"""The real robot's imperfections, modelled by the simulation layer (``[perturbations]``).

One idea per module, each a small class with its model and units in its docstring:
:mod:`~.seeds` (one random stream per source), :mod:`~.beliefs` (the controllers' belief
about the object), :mod:`~.link_masses` (the simulated arms' link masses), :mod:`~.sensing`
(joint encoders, velocity estimate, wrist sensors), :mod:`~.timing` (control period,
latency, jitter), :mod:`~.actuation` (torque loop lag, noise, ripple), :mod:`~.pushes`
(wrenches on the object), composed by :class:`~.loop.PerturbedLoop`, which the runner calls.
The controllers never see the truth: they read what :meth:`PerturbedLoop.sense` gives them.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from coop_qp.scenario.perturbations import Perturbations
from coop_qp.scenario.task_file import Scenario
from coop_qp.simulation.perturbations.beliefs import draw_belief
from coop_qp.simulation.perturbations.loop import PerturbedLoop
from coop_qp.simulation.perturbations.seeds import RandomStreams


def perturb_belief(
    scenario: Scenario, streams: RandomStreams
) -> tuple[Scenario, dict[str, Any] | None]:
    """The scenario with the controllers' belief drawn around its own (``[belief]`` or the
    truth) when ``[perturbations]`` asks for belief errors, and the drawn values (None when
    it asks for none)."""
    p = scenario.perturbations
    if not (p.object_mass_error or p.object_com_error_m or p.object_inertia_error):
        return scenario, None
    belief = draw_belief(scenario.belief, scenario.object.size, p, streams["belief"])
    drawn = {
        "mass": belief.mass,
        "com": belief.com.tolist(),
        "inertia": belief.inertia.tolist(),
        "nominal_mass": scenario.belief.mass,
        "nominal_com": scenario.belief.com.tolist(),
    }
    return dataclasses.replace(scenario, belief=belief), drawn


__all__ = ["Perturbations", "PerturbedLoop", "RandomStreams", "draw_belief", "perturb_belief"]
