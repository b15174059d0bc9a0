"""The whole-body cooperative QP: its problem data model, tasks and constraints, the
persistent solver with relaxation, the ``qp`` / ``qp_minimax`` controllers and the ``qp``
allocator (importing :mod:`coop_qp.qp.controller` registers them)."""

from coop_qp.qp.layout import Layout, TorqueFormulation
from coop_qp.qp.problem import Block, Priority, QPProblem, QPSolution, Residuals, kkt_residuals
from coop_qp.qp.relaxation import RELAXATION_ORDER, RelaxedSolution, RelaxingSolver
from coop_qp.qp.solver import Backend, ProxQPSolver, QpsolversSolver, Tolerances, make_solver

__all__ = [
    "RELAXATION_ORDER",
    "Backend",
    "Block",
    "Layout",
    "Priority",
    "ProxQPSolver",
    "QPProblem",
    "QPSolution",
    "QpsolversSolver",
    "RelaxedSolution",
    "RelaxingSolver",
    "Residuals",
    "Tolerances",
    "TorqueFormulation",
    "kkt_residuals",
    "make_solver",
]
