"""Controllers, one per file: each maps the team's state arrays to joint torques.

:mod:`~coop_qp.controllers.registry` names them for task files and the command line.
"""

from coop_qp.controllers.adaptive import AdaptiveController, AdaptiveParams
from coop_qp.controllers.augmented_object import AugmentedObjectController, AugmentedObjectParams
from coop_qp.controllers.controller import Controller, ControlOutput
from coop_qp.controllers.qp import (
    MinimaxQPController,
    MinimaxQPParams,
    QPController,
    QPParams,
)

__all__ = [
    "AdaptiveController",
    "AdaptiveParams",
    "AugmentedObjectController",
    "AugmentedObjectParams",
    "ControlOutput",
    "Controller",
    "MinimaxQPController",
    "MinimaxQPParams",
    "QPController",
    "QPParams",
]
