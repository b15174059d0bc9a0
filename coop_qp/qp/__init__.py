"""A generic QP toolkit: the problem data model with named constraint blocks and KKT
residuals, a builder, the persistent checked solvers and the prioritized relaxation. It knows
nothing of robots; the cooperative formulation is in :mod:`coop_qp.qp.cooperative`."""

from coop_qp.qp.problem import Block, Priority, QPProblem, QPSolution, Residuals, kkt_residuals
from coop_qp.qp.relaxation import RELAXATION_ORDER, RelaxedSolution, RelaxingSolver
from coop_qp.qp.solver import Backend, ProxQPSolver, QpsolversSolver, Tolerances, make_solver

__all__ = [
    "RELAXATION_ORDER",
    "Backend",
    "Block",
    "Priority",
    "ProxQPSolver",
    "QPProblem",
    "QPSolution",
    "QpsolversSolver",
    "RelaxedSolution",
    "RelaxingSolver",
    "Residuals",
    "Tolerances",
    "kkt_residuals",
    "make_solver",
]
