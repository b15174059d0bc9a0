"""coop_qp: several torque-controlled arms rigidly holding one object, moving it together.

Quick start::

    import coop_qp
    result = coop_qp.run("two_panda_box")        # MuJoCo closed loop, Khatib + alpha
    print(result.metrics.position_error_max_m)
    table = coop_qp.compare("two_panda_box").to_frame()      # every allocator, side by side
    found = coop_qp.stress("stress_panda_ur5", "object.mass", 1.0, 30.0, "runs.jsonl")
    print(found.limits, found.bound_by)                   # heaviest ok box per strategy
    trials = coop_qp.campaign("perturbed_two_panda", 50, "campaign.jsonl")
    print(trials.to_frame())          # success rate with its 95 % interval, per strategy
"""

from coop_qp.api import RunResult, run
from coop_qp.arms.robot import Robot
from coop_qp.exceptions import CoopQPError
from coop_qp.models.rigid_object import InertialParameters, RigidObject
from coop_qp.models.team import Team, TeamState
from coop_qp.scenario.task_file import Scenario, load_scenario
from coop_qp.studies.campaign import CampaignResult, campaign
from coop_qp.studies.compare import CompareResult, compare
from coop_qp.studies.stress import Direction, StressResult, stress
from coop_qp.version import __version__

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
    "Team",
    "TeamState",
    "__version__",
    "campaign",
    "compare",
    "load_scenario",
    "run",
    "stress",
]
