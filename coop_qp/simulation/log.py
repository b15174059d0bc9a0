"""The record of one closed-loop run: what was commanded and what MuJoCo did.

A :class:`RunLog` is what metrics, plots, the replay viewer and ``coop-qp replay`` read.
It is saved as one ``.npz`` file (arrays) with a JSON header (names and settings).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from coop_qp.models.rigid_object import InertialParameters


@dataclass
class ArmRecord:
    """Static description of one arm in a run."""

    name: str
    model: str  # robot definition name, see robots/
    base: np.ndarray  # (4, 4) homogeneous base placement in the world
    grasp: np.ndarray  # (4, 4) hand frame in the object frame
    torque_limit: np.ndarray  # (n,) [N m]


@dataclass
class RunLog:
    """Time series of a run, sampled every control tick.

    Attributes:
        task: scenario name.
        controller, allocator: what ran.
        arms: static arm descriptions.
        object_size: box edge lengths [m]; object_mass [kg]; object_com [m, object frame].
        t: (T,) time [s].
        q, qd, tau: per arm (T, n_i): joint positions [rad], velocities [rad/s], commanded
            torques [N m] (before MuJoCo's actuator clamping).
        object_pose: (T, 4, 4) measured object frame placement (MuJoCo free body).
        desired_pose: (T, 4, 4) desired object frame placement.
        grasp_wrenches: (T, N, 6) wrench each weld applies to the object [N; N m], world
            axes, moments about the grasp point.
        internal_wrenches: (T, N, 6) the internal (null-space) part of grasp_wrenches.
        tick_time: (T,) controller wall time per tick [s].
        extra: controller-specific series (T, ...) by name, e.g. parameter estimates.
        status: "ok" or what went wrong.
        object_inertia: (3, 3) the true inertia about the centre of mass [kg m^2], object
            axes (None in logs saved before it was recorded).
    """

    task: str
    controller: str
    allocator: str
    arms: list[ArmRecord]
    object_size: np.ndarray
    object_mass: float
    object_com: np.ndarray
    t: np.ndarray
    q: list[np.ndarray]
    qd: list[np.ndarray]
    tau: list[np.ndarray]
    object_pose: np.ndarray
    desired_pose: np.ndarray
    grasp_wrenches: np.ndarray
    internal_wrenches: np.ndarray
    tick_time: np.ndarray
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    status: str = "ok"
    object_inertia: np.ndarray | None = None

    @property
    def ticks(self) -> int:
        return int(self.t.shape[0])

    @property
    def truth(self) -> InertialParameters | None:
        """The object the simulator moved (None when the log lacks its inertia)."""
        if self.object_inertia is None:
            return None
        return InertialParameters(self.object_mass, self.object_com, self.object_inertia)

    def save(self, path: str | Path) -> Path:
        """Write the log to ``path`` (``.npz``); returns the path written."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_suffix(".npz")
        header: dict[str, Any] = {
            "task": self.task,
            "controller": self.controller,
            "allocator": self.allocator,
            "status": self.status,
            "object_mass": self.object_mass,
            "arms": [{"name": a.name, "model": a.model} for a in self.arms],
            "extra": sorted(self.extra),
        }
        arrays: dict[str, np.ndarray] = {
            "header": np.array(json.dumps(header)),
            "object_size": self.object_size,
            "object_com": self.object_com,
            "t": self.t,
            "object_pose": self.object_pose,
            "desired_pose": self.desired_pose,
            "grasp_wrenches": self.grasp_wrenches,
            "internal_wrenches": self.internal_wrenches,
            "tick_time": self.tick_time,
        }
        if self.object_inertia is not None:
            arrays["object_inertia"] = self.object_inertia
        for i, a in enumerate(self.arms):
            arrays[f"arm{i}_base"] = a.base
            arrays[f"arm{i}_grasp"] = a.grasp
            arrays[f"arm{i}_torque_limit"] = a.torque_limit
            arrays[f"arm{i}_q"] = self.q[i]
            arrays[f"arm{i}_qd"] = self.qd[i]
            arrays[f"arm{i}_tau"] = self.tau[i]
        for k, v in self.extra.items():
            arrays[f"extra_{k}"] = v
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(path, **arrays)  # type: ignore[arg-type]
        return path

    @classmethod
    def load(cls, path: str | Path) -> RunLog:
        """Read a log written by :meth:`save`."""
        with np.load(Path(path), allow_pickle=False) as z:
            header = json.loads(str(z["header"]))
            arms = [
                ArmRecord(
                    name=a["name"],
                    model=a["model"],
                    base=z[f"arm{i}_base"],
                    grasp=z[f"arm{i}_grasp"],
                    torque_limit=z[f"arm{i}_torque_limit"],
                )
                for i, a in enumerate(header["arms"])
            ]
            n = len(arms)
            return cls(
                task=header["task"],
                controller=header["controller"],
                allocator=header["allocator"],
                status=header["status"],
                arms=arms,
                object_size=z["object_size"],
                object_mass=float(header["object_mass"]),
                object_com=z["object_com"],
                t=z["t"],
                q=[z[f"arm{i}_q"] for i in range(n)],
                qd=[z[f"arm{i}_qd"] for i in range(n)],
                tau=[z[f"arm{i}_tau"] for i in range(n)],
                object_pose=z["object_pose"],
                desired_pose=z["desired_pose"],
                grasp_wrenches=z["grasp_wrenches"],
                internal_wrenches=z["internal_wrenches"],
                tick_time=z["tick_time"],
                extra={k: z[f"extra_{k}"] for k in header["extra"]},
                object_inertia=z["object_inertia"] if "object_inertia" in z.files else None,
            )
