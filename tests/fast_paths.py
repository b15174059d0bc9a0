"""Test helper: a QP controller with its compiled blocks path, also without numba."""

from __future__ import annotations

from coop_qp.controllers.fast_qp import FastQP
from coop_qp.controllers.qp import QPController
from coop_qp.kernels import JIT


def with_blocks(ctrl: QPController) -> QPController:
    """``ctrl`` with its blocks path; without numba (COOP_QP_NO_JIT=1) the same blocks are
    built interpreted (the controller itself declines them there: too slow to run)."""
    if ctrl.fast is None and not JIT:
        ctrl.fast = FastQP(
            ctrl.team, ctrl.trajectory, ctrl.settings, ctrl.layout,
            (ctrl.point, ctrl.Kp, ctrl.Kd), (ctrl.internal_body, ctrl.internal_rows),
            ctrl.params.friction_compensation,
        )  # fmt: skip
    return ctrl
