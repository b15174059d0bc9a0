"""The runner's per-step read-out in one compiled call (:mod:`coop_qp.kernels.readout`).

:func:`step_readout_for` returns a :class:`StepReadout` where it covers the scene (kernels
compiled, dense constraint Jacobians), else None and the runner uses the readable methods
(:meth:`Scene.grasp_wrenches`, :meth:`Scene.grasp_points`,
:func:`coop_qp.models.grasp.split_wrenches`, :meth:`Scene.weld_violation`), which the tests
compare this with to 1e-12.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from coop_qp.kernels import JIT
from coop_qp.kernels.readout import step_readout
from coop_qp.models.grasp import internal_wrenches
from coop_qp.simulation.mujoco_scene import Scene


@dataclass(frozen=True)
class StepMeasurements:
    """One step's measurements (arrays owned by the caller: fresh every step, or the
    caller's own rows).

    Attributes:
        wrenches: (N, 6) weld wrenches on the object about each grasp point [N; N m], world.
        points: (N, 3) grasp points [m], world.
        internal: (N, 6) their non-squeezing internal part [N; N m].
        wrenches_finite, state_finite: no NaN or inf in the wrenches / in qpos and qvel.
        speed: the largest arm joint speed [rad/s].
        violation: the largest weld residual [m or rad].
    """

    wrenches: np.ndarray
    points: np.ndarray
    internal: np.ndarray
    wrenches_finite: bool
    state_finite: bool
    speed: float
    violation: float


def step_readout_refusal(scene: Scene) -> str | None:
    """Why the compiled read-out does not cover ``scene``, or None if it does."""
    if not JIT:
        return "the kernels are not compiled (numba missing or COOP_QP_NO_JIT=1)"
    if mujoco.mj_isSparse(scene.model):
        return "sparse constraint Jacobians"
    if scene.has_contacts:
        return "friction pads (their wrenches come from the contacts, not the welds)"
    return None


class StepReadout:
    """Weld wrenches, grasp points, internal split and divergence figures of the last step."""

    def __init__(self, scene: Scene) -> None:
        m = scene.model
        self.scene = scene
        self.weld_slot = np.full(m.neq, -1, dtype=np.int64)
        for k, eq in enumerate(scene.weld_ids):
            self.weld_slot[eq] = k
        names = [
            p + scene._hand_body_name(r) for r, p in zip(scene.arms, scene.prefixes, strict=True)
        ]
        self.hand_body = np.array([m.body(name).id for name in names], dtype=np.int64)
        self.hand_offset = np.array([scene._hand_offset(r).translation for r in scene.arms])
        self.arm_dofs = np.concatenate(scene.arm_dofs).astype(np.int64)
        self.obj_dof = int(scene.object_dofs[0])
        self.obj_qpos = int(scene.object_qpos)
        self.equality = int(mujoco.mjtConstraint.mjCNSTR_EQUALITY)
        self.read()  # load (or compile) the kernel now, not in the first step

    def read(
        self, wrenches: np.ndarray | None = None, internal: np.ndarray | None = None
    ) -> StepMeasurements:
        """The measurements of the last ``mj_step``/``mj_forward``.

        Args:
            wrenches, internal: (N, 6) C-contiguous float arrays to write the weld wrenches
                and their internal part into (the runner gives its recorder's rows, so that
                a step makes no new array); None: fresh ones.
        """
        d, m = self.scene.data, self.scene.model
        N = self.hand_body.size
        wrenches = np.empty((N, 6)) if wrenches is None else wrenches
        internal = np.empty((N, 6)) if internal is None else internal
        points = np.empty((N, 3))
        fw, fs, speed, violation = step_readout(
            d.nefc, d.efc_type, d.efc_id, d.efc_J, d.efc_force, d.efc_pos, m.nv,
            self.equality, self.weld_slot, self.obj_dof, self.obj_qpos, d.qpos, d.qvel,
            d.xpos, d.xmat, self.hand_body, self.hand_offset, self.arm_dofs,
            wrenches, points,
        )  # fmt: skip
        internal[:] = internal_wrenches(wrenches, points)
        return StepMeasurements(
            wrenches, points, internal, bool(fw), bool(fs), float(speed), float(violation)
        )


def step_readout_for(scene: Scene) -> StepReadout | None:
    """A :class:`StepReadout` where it covers ``scene``, else None."""
    return StepReadout(scene) if step_readout_refusal(scene) is None else None
