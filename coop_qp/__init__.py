"""coop_qp: several torque-controlled arms rigidly holding one object, moving it together.

Quick start::

    import coop_qp
    result = coop_qp.run("two_panda_box")        # MuJoCo closed loop, Khatib + alpha
    print(result.metrics.position_error_max_m)
"""

from coop_qp.api import RunResult, run
from coop_qp.arms.robot import Robot
from coop_qp.exceptions import CoopQPError
from coop_qp.models.rigid_object import InertialParameters, RigidObject
from coop_qp.models.team import Team, TeamState
from coop_qp.scenario.task_file import Scenario, load_scenario

__version__ = "0.1.0"

__all__ = [
    "CoopQPError",
    "InertialParameters",
    "RigidObject",
    "Robot",
    "RunResult",
    "Scenario",
    "Team",
    "TeamState",
    "__version__",
    "load_scenario",
    "run",
]
