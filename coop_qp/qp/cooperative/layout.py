"""The decision variables of the whole-body QP and their named slices.

``x = [qdd_1 .. qdd_N, F_1 .. F_N, a, (u_1 .. u_N), (t)]``:

* ``qdd_i`` (n_i) joint accelerations of arm i [rad/s^2];
* ``F_i`` (6) the wrench hand i applies to the object, world axes, moment about the
  grasp point (hand frame origin) [N; N m];
* ``a`` (6) the classical acceleration of the object operational point O [m/s^2; rad/s^2];
* ``u_i`` (n_i), explicit-torque formulation only: commanded torques divided by their
  limits, ``u_ij = tau_ij / taubar_ij`` [-];
* ``t`` (1), minimax variant only: the largest ``|tau_ij| / taubar_ij`` [-].
"""

from __future__ import annotations

from collections.abc import Sequence
from enum import Enum

from coop_qp.qp.problem import Block


class TorqueFormulation(Enum):
    """Joint torques as decision variables (``explicit``) or substituted by the arm
    dynamics (``eliminated``: ``tau_i = A_i qdd_i + J_i^T F_i + h_i``)."""

    ELIMINATED = "eliminated"
    EXPLICIT = "explicit"


class Layout:
    """Sizes and slices of the QP variables for a team.

    Args:
        dofs: joints per arm.
        formulation: whether torques are variables.
        minimax: whether the peak-ratio variable ``t`` is present.
    """

    def __init__(
        self, dofs: Sequence[int], formulation: TorqueFormulation, minimax: bool = False
    ) -> None:
        self.dofs = list(dofs)
        self.formulation = formulation
        self.minimax = minimax
        blocks: list[Block] = []
        k = 0

        def add(name: str, size: int) -> slice:
            nonlocal k
            blocks.append(Block(name, k, k + size))
            k += size
            return slice(k - size, k)

        self.qdd = [add(f"qdd:{i}", n) for i, n in enumerate(self.dofs)]
        self.F = [add(f"F:{i}", 6) for i in range(len(self.dofs))]
        self.a = add("a", 6)
        self.u = (
            [add(f"u:{i}", n) for i, n in enumerate(self.dofs)]
            if formulation is TorqueFormulation.EXPLICIT
            else []
        )
        self.t = add("t", 1) if minimax else None
        self.n = k
        self.blocks = tuple(blocks)

    @property
    def n_arms(self) -> int:
        return len(self.dofs)

    @property
    def n_joints(self) -> int:
        return sum(self.dofs)

    @property
    def explicit(self) -> bool:
        return self.formulation is TorqueFormulation.EXPLICIT

    @property
    def wrenches(self) -> slice:
        """All grasp wrenches, stacked (6N)."""
        return slice(self.F[0].start, self.F[-1].stop)
