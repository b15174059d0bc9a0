"""``[perturbations]``: the real robot's imperfections a task asks the simulation to model.

A typed, checked record of every model's parameters; the models themselves live in the
simulation layer (:mod:`coop_qp.simulation.perturbations`), never in the controllers, which
see only what a real controller would. Every field is optional and zero (or ``"measured"``)
by default: an absent or all-zero table is today's ideal run, bit for bit
(:attr:`Perturbations.active` is False and the runner takes its ideal path).

``docs/tasks.md`` lists every field with its unit; ``docs/perturbations.md`` states each
model.
"""

from __future__ import annotations

import dataclasses
import enum
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from coop_qp.exceptions import ScenarioError
from coop_qp.params import convert, from_table, param, unknown_keys

MAX_RELATIVE_ERROR = 0.3
"""Largest relative std of a mass or inertia draw: a draw below 10 % of the nominal value is
redrawn, which at 0.3 happens once in 700 draws and leaves the std within 0.5 % of the one
asked for."""

MAX_TICKS_DELAY = 1000  # [ticks] bound on latency, jitter and control period (a typo)


class VelocitySource(enum.StrEnum):
    """Where the controllers' joint velocities come from."""

    MEASURED = "measured"  # the simulator's velocity, plus ``joint_velocity_noise``
    DIFFERENCE = "difference"  # a filtered difference of the measured positions


@dataclass(frozen=True)
class PushSpec:
    """One ``[[perturbations.pushes]]`` entry: a wrench on the object during a time window.

    Attributes:
        at_s: start [s] on the task's clock.
        duration_s: how long it acts [s] (rounded to whole simulation steps).
        force_N: (3,) force [N], world axes.
        torque_Nm: (3,) pure torque [N m], world axes.
        point: (3,) where the force acts [m], object frame (default its origin).
    """

    at_s: float
    duration_s: float
    force_N: np.ndarray
    torque_Nm: np.ndarray
    point: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        return {
            "at_s": self.at_s,
            "duration_s": self.duration_s,
            "force_N": self.force_N.tolist(),
            "torque_Nm": self.torque_Nm.tolist(),
            "point": self.point.tolist(),
        }


@dataclass(frozen=True)
class Perturbations:
    """The models of ``[perturbations]`` and their parameters (all off by default).

    Attributes:
        seed: every random draw of the run comes from it (``--seed`` overrides it).
        object_mass_error: relative std of the controllers' believed object mass.
        object_com_error_m: std per axis of the believed centre of mass [m], object frame.
        object_inertia_error: relative std of each believed principal moment of inertia.
        link_mass_error: relative std of the simulated arms' link masses (and inertias).
        joint_position_noise: std of the measured joint positions [rad].
        joint_velocity_noise: std of the measured joint velocities [rad/s].
        encoder_resolution: quantization step of the measured joint positions [rad].
        velocity_from: ``measured`` or ``difference`` of the measured positions.
        velocity_filter_hz: cutoff of the first-order filter on the difference [Hz]; 0: none.
        wrench_force_noise: std of the wrist force readings [N] per axis.
        wrench_torque_noise: std of the wrist torque readings [N m] per axis.
        latency_ticks: the state the torque is computed from is this many steps old.
        control_period_ticks: the controllers run every this many steps, the command held
            in between (0 or 1: every step).
        jitter_ticks: extra delay of each command, uniform in 0..jitter_ticks steps.
        torque_bandwidth_hz: bandwidth of the joint torque loop (first-order lag) [Hz];
            0: instantaneous.
        torque_noise: std of the torque added at each joint, fraction of its limit.
        torque_ripple: amplitude of a position-dependent ripple, fraction of each limit.
        torque_ripple_cycles: ripple periods per joint revolution.
        pushes: wrenches applied to the object (:class:`PushSpec`).
    """

    seed: int = param(0, nonnegative=True, help="seed of every random draw of the run")
    object_mass_error: float = param(
        0.0, nonnegative=True, unit="-", help="relative std of the believed object mass"
    )
    object_com_error_m: float = param(
        0.0, nonnegative=True, unit="m", help="std per axis of the believed centre of mass"
    )
    object_inertia_error: float = param(
        0.0, nonnegative=True, unit="-", help="relative std of each believed principal moment"
    )
    link_mass_error: float = param(
        0.0, nonnegative=True, unit="-", help="relative std of the simulated link masses"
    )
    joint_position_noise: float = param(
        0.0, nonnegative=True, unit="rad", help="std of the measured joint positions"
    )
    joint_velocity_noise: float = param(
        0.0, nonnegative=True, unit="rad/s", help="std of the measured joint velocities"
    )
    encoder_resolution: float = param(
        0.0, nonnegative=True, unit="rad", help="quantization step of the joint positions"
    )
    velocity_from: VelocitySource = param(
        VelocitySource.MEASURED, help="joint velocities: 'measured' or 'difference'"
    )
    velocity_filter_hz: float = param(
        0.0, nonnegative=True, unit="Hz", help="cutoff of the velocity filter (difference)"
    )
    wrench_force_noise: float = param(
        0.0, nonnegative=True, unit="N", help="std of the wrist force readings per axis"
    )
    wrench_torque_noise: float = param(
        0.0, nonnegative=True, unit="N m", help="std of the wrist torque readings per axis"
    )
    latency_ticks: int = param(0, nonnegative=True, unit="steps", help="age of the state used")
    control_period_ticks: int = param(
        0, nonnegative=True, unit="steps", help="controller runs every this many steps"
    )
    jitter_ticks: int = param(0, nonnegative=True, unit="steps", help="random extra delay")
    torque_bandwidth_hz: float = param(
        0.0, nonnegative=True, unit="Hz", help="torque loop bandwidth (first-order lag)"
    )
    torque_noise: float = param(
        0.0, nonnegative=True, unit="-", help="torque noise std, fraction of the limit"
    )
    torque_ripple: float = param(
        0.0, nonnegative=True, unit="-", help="ripple amplitude, fraction of the limit"
    )
    torque_ripple_cycles: float = param(
        200.0, positive=True, unit="1/rev", help="ripple periods per joint revolution"
    )
    pushes: tuple[PushSpec, ...] = ()

    def __post_init__(self) -> None:
        for name in ("object_mass_error", "object_inertia_error", "link_mass_error"):
            if getattr(self, name) > MAX_RELATIVE_ERROR:
                raise ValueError(
                    f"'{name}' is a relative std of at most {MAX_RELATIVE_ERROR:g} (a draw "
                    f"below 10 % of the nominal value is redrawn), got {getattr(self, name)!r}."
                )
        for name in ("latency_ticks", "control_period_ticks", "jitter_ticks"):
            if getattr(self, name) > MAX_TICKS_DELAY:
                raise ValueError(
                    f"'{name}' must be at most {MAX_TICKS_DELAY} steps, got {getattr(self, name)}."
                )
        if self.velocity_from is VelocitySource.DIFFERENCE and self.joint_velocity_noise > 0:
            raise ValueError(
                "'joint_velocity_noise' applies to measured velocities; with velocity_from = "
                "'difference' the velocities' noise comes from the positions' (set "
                "joint_position_noise or encoder_resolution instead)."
            )
        if self.velocity_filter_hz > 0 and self.velocity_from is not VelocitySource.DIFFERENCE:
            raise ValueError(
                "'velocity_filter_hz' filters the difference of positions: set velocity_from "
                "= 'difference' to use it."
            )

    @property
    def active(self) -> bool:
        """Whether any model is on (the seed, a control period of 1 and the ripple's period
        alone change nothing)."""
        amounts = (
            self.object_mass_error,
            self.object_com_error_m,
            self.object_inertia_error,
            self.link_mass_error,
            self.joint_position_noise,
            self.joint_velocity_noise,
            self.encoder_resolution,
            self.wrench_force_noise,
            self.wrench_torque_noise,
            self.latency_ticks,
            self.jitter_ticks,
            self.torque_bandwidth_hz,
            self.torque_noise,
            self.torque_ripple,
        )
        return bool(
            any(a > 0 for a in amounts)
            or self.period > 1
            or self.velocity_from is VelocitySource.DIFFERENCE
            or self.pushes
        )

    @property
    def period(self) -> int:
        """Control period [steps], at least 1."""
        return max(1, self.control_period_ticks)

    def with_seed(self, seed: int | None) -> Perturbations:
        """The same models with another seed (None: unchanged).

        Raises:
            ValueError: ``seed`` is not a non-negative integer.
        """
        if seed is None:
            return self
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ValueError(f"a seed is a non-negative integer, got {seed!r}.")
        return dataclasses.replace(self, seed=int(seed))

    def to_dict(self) -> dict[str, Any]:
        """Every parameter, JSON-able."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name == "pushes":
                out[f.name] = [p.to_dict() for p in value]
            elif isinstance(value, enum.Enum):
                out[f.name] = value.value
            else:
                out[f.name] = value
        return out


_PUSH_FIELDS = {"at_s", "duration_s", "force_N", "torque_Nm", "point"}


def _push(path: str | Path, prefix: str, entry: Any, size: np.ndarray) -> PushSpec:
    """One push: a window after 0, a force or a torque, a point inside the box."""
    if not isinstance(entry, dict):
        raise ScenarioError(path, prefix.rstrip("."), f"must be a table, got {entry!r}.")
    unknown_keys(path, prefix, entry, _PUSH_FIELDS)

    def get(name: str, tp: Any, default: Any, **meta: Any) -> Any:
        if name not in entry:
            if default is ...:
                raise ScenarioError(path, f"{prefix}{name}", "required field is missing.")
            return default
        return convert(path, f"{prefix}{name}", entry[name], tp, meta)

    push = PushSpec(
        at_s=get("at_s", float, ..., nonnegative=True, unit="s"),
        duration_s=get("duration_s", float, ..., positive=True, unit="s"),
        force_N=get("force_N", np.ndarray, np.zeros(3), length=3, unit="N"),
        torque_Nm=get("torque_Nm", np.ndarray, np.zeros(3), length=3, unit="N m"),
        point=get("point", np.ndarray, np.zeros(3), length=3, unit="m"),
    )
    if np.any(np.abs(push.point) > size / 2 + 1e-9):
        raise ScenarioError(
            path,
            f"{prefix}point",
            f"must lie on or inside the box (half edges {(size / 2).tolist()} m, object "
            f"frame), got {push.point.tolist()}.",
        )
    return push


def parse_perturbations(table: Any, path: str | Path, size: np.ndarray) -> Perturbations:
    """``[perturbations]`` into a checked :class:`Perturbations`; the errors name the file,
    the field, the bad value and what is allowed (unknown fields are errors).

    Args:
        table: the parsed TOML table.
        path: the task file (for messages).
        size: (3,) the box's edge lengths [m] (a push acts on or inside it).
    """
    if not isinstance(table, dict):
        raise ScenarioError(path, "perturbations", f"must be a table, got {table!r}.")
    raw_pushes = table.get("pushes", [])
    if not isinstance(raw_pushes, list):
        raise ScenarioError(
            path,
            "perturbations.pushes",
            f"must be a list of tables [[perturbations.pushes]] (at_s, duration_s, force_N, "
            f"torque_Nm, point), got {raw_pushes!r}.",
        )
    pushes = tuple(
        _push(path, f"perturbations.pushes[{k}].", e, size) for k, e in enumerate(raw_pushes)
    )
    scalars = {k: v for k, v in table.items() if k != "pushes"}
    unknown_keys(
        path, "perturbations.", scalars, {f.name for f in dataclasses.fields(Perturbations)}
    )
    record = from_table(Perturbations, scalars, path, "perturbations.")
    return dataclasses.replace(record, pushes=pushes)
