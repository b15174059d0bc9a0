"""coop_qp: several torque-controlled arms holding one object, moving it together.

Quick start::

    import coop_qp
    result = coop_qp.run("two_panda_box")        # MuJoCo closed loop, Khatib + alpha
    print(result.metrics.position_error_max_m)
    heavier = coop_qp.run("two_panda_box", overrides={"object.mass": 3.5})
    table = coop_qp.compare("two_panda_box").to_frame()      # every allocator, side by side
    found = coop_qp.stress("stress_panda_ur5", "object.mass", 1.0, 30.0, "runs.jsonl")
    print(found.limits, found.bound_by)                   # heaviest ok box per strategy
    trials = coop_qp.campaign("perturbed_two_panda", 50, "campaign.jsonl")
    print(trials.to_frame())          # success rate with its 95 % interval, per strategy

This works as it stands in a script (no ``if __name__ == "__main__":`` guard needed: the
worker processes of ``stress`` and ``sweep`` do not re-import the script), under
``python -c`` and in a notebook.

Importing the package is cheap: MuJoCo, Pinocchio, numba and SciPy are imported when a name
that needs them is first used (``coop_qp.run``, ``coop_qp.Robot``, ...).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from coop_qp.exceptions import CoopQPError
from coop_qp.version import __version__

if TYPE_CHECKING:
    from coop_qp.api import RunResult, run
    from coop_qp.arms.robot import Robot
    from coop_qp.models.rigid_object import InertialParameters, RigidObject
    from coop_qp.models.team import Team, TeamState
    from coop_qp.scenario.task_file import Scenario, load_scenario
    from coop_qp.studies.campaign import CampaignResult, campaign
    from coop_qp.studies.compare import CompareResult, compare
    from coop_qp.studies.stress import Direction, StressResult, stress
    from coop_qp.studies.sweep import SweepResult
    from coop_qp.studies.sweep import run_sweep as sweep

# name -> (module, attribute): imported on first use (PEP 562).
_LAZY: dict[str, tuple[str, str]] = {
    "RunResult": ("coop_qp.api", "RunResult"),
    "run": ("coop_qp.api", "run"),
    "Robot": ("coop_qp.arms.robot", "Robot"),
    "InertialParameters": ("coop_qp.models.rigid_object", "InertialParameters"),
    "RigidObject": ("coop_qp.models.rigid_object", "RigidObject"),
    "Team": ("coop_qp.models.team", "Team"),
    "TeamState": ("coop_qp.models.team", "TeamState"),
    "Scenario": ("coop_qp.scenario.task_file", "Scenario"),
    "load_scenario": ("coop_qp.scenario.task_file", "load_scenario"),
    "CampaignResult": ("coop_qp.studies.campaign", "CampaignResult"),
    "campaign": ("coop_qp.studies.campaign", "campaign"),
    "CompareResult": ("coop_qp.studies.compare", "CompareResult"),
    "compare": ("coop_qp.studies.compare", "compare"),
    "Direction": ("coop_qp.studies.stress", "Direction"),
    "StressResult": ("coop_qp.studies.stress", "StressResult"),
    "stress": ("coop_qp.studies.stress", "stress"),
    "SweepResult": ("coop_qp.studies.sweep", "SweepResult"),
    "sweep": ("coop_qp.studies.sweep", "run_sweep"),
}


def __getattr__(name: str) -> Any:
    """The public names of the API, imported when first asked for."""
    try:
        module, attribute = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'coop_qp' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), attribute)
    globals()[name] = value  # later lookups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})


__all__ = [
    "CampaignResult",
    "CompareResult",
    "CoopQPError",
    "Direction",
    "InertialParameters",
    "RigidObject",
    "Robot",
    "RunResult",
    "Scenario",
    "StressResult",
    "SweepResult",
    "Team",
    "TeamState",
    "__version__",
    "campaign",
    "compare",
    "load_scenario",
    "run",
    "stress",
    "sweep",
]
