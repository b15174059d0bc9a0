"""The record of one closed-loop run: what was commanded and what MuJoCo did.

A :class:`RunLog` is what metrics, plots, the replay viewer and ``coop-qp replay`` read.
It is saved as one ``.npz`` file (arrays) with a JSON header (names and settings), the one
format :meth:`RunLog.load` reads back; :meth:`RunLog.save` also writes the per-tick table as
Parquet and the run as MCAP (Foxglove) for other tools (:mod:`coop_qp.simulation.log_formats`).
"""

from __future__ import annotations

import json
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from coop_qp.arguments import path_arg
from coop_qp.arms.robot import Robot
from coop_qp.bounds import MAX_TICK_S, MAX_TICKS, array_too_large
from coop_qp.exceptions import CoopQPError, RunLogError
from coop_qp.models.rigid_object import InertialParameters
from coop_qp.outputs import atomic_path, is_stream


@dataclass
class ArmRecord:
    """Static description of one arm in a run."""

    name: str
    model: str  # robot definition name, see robots/
    base: np.ndarray  # (4, 4) homogeneous base placement in the world
    grasp: np.ndarray  # (4, 4) hand frame in the object frame
    torque_limit: np.ndarray  # (n,) [N m]
    position_lower: np.ndarray | None = None  # (n,) [rad]; None in logs saved before 0.2
    position_upper: np.ndarray | None = None  # (n,) [rad]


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
        provenance: what produced the run (task file text, controller and allocator
            parameters, dt [s], package version, UTC timestamp); empty when unknown.
        perturbations: what world the run was measured in (``[perturbations]``): the
            parameters (``params``), the ``seed`` and the drawn values (``drawn``: belief,
            link mass factors, ripple phases, command delays, push impulses); empty for an
            ideal run. Its per-step series are in ``extra`` (applied torques, pushes).
        source: the file :meth:`load` read it from (None for a log made in this process).
        fast_path: the compiled path the controller ran (None: none, the reference code).
        fast_path_refusal: why the controller ran no compiled path (None when it did);
            :data:`PATH_NOT_RECORDED` for a log saved before the path was recorded.
        reference_ticks: ticks of this run that the controller's readable reference code
            computed (the compiled path declined or fell back, or there is none).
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
    provenance: dict[str, Any] = field(default_factory=dict)
    perturbations: dict[str, Any] = field(default_factory=dict)
    source: Path | None = None  # the file it was loaded from, if any
    fast_path: str | None = None
    fast_path_refusal: str | None = None
    reference_ticks: int = 0

    @property
    def ticks(self) -> int:
        return int(self.t.shape[0])

    @property
    def truth(self) -> InertialParameters | None:
        """The object the simulator moved (None when the log lacks its inertia)."""
        if self.object_inertia is None:
            return None
        return InertialParameters(self.object_mass, self.object_com, self.object_inertia)

    def robots(self) -> list[Robot]:
        """The logged arms, built from their robot files at their logged bases.

        Raises:
            RunLogError: a robot file no longer matches the log (changed or removed since
                the run was saved); names the robot and its file.
        """
        where = self.source or f"of task {self.task!r}"
        out = []
        for a, q in zip(self.arms, self.q, strict=True):
            try:
                robot = Robot(a.model, base=pin.SE3(np.asarray(a.base, dtype=float)), name=a.name)
            except CoopQPError as exc:
                raise RunLogError(where, f"arm {a.name!r} cannot be rebuilt: {exc}") from exc
            if robot.nv != q.shape[1]:
                raise RunLogError(
                    where,
                    f"arm {a.name!r} has {q.shape[1]} joints in the log but robot {a.model!r} "
                    f"({robot.definition.source}) has {robot.nv}: the robot file changed since "
                    f"the run was saved. Restore it, or run the task again.",
                )
            out.append(robot)
        return out

    def to_frame(self) -> Any:
        """The per-tick series as a pandas DataFrame, one row per tick.

        Columns (see :mod:`coop_qp.simulation.log_formats`): ``t`` [s]; per arm
        ``left.q3`` [rad], ``left.qd3`` [rad/s], ``left.tau3`` [N m] (joint index from 0);
        ``object.x`` ... [m] and ``object.qw`` ... (quaternion), world frame, and the same
        for ``desired``; per arm the grasp wrench on the object ``left.fx`` ... [N],
        ``left.mx`` ... [N m] (world axes, about the grasp point) and its internal part
        ``left.internal.fx`` ...; ``tick_time_s`` [s]; the controller's series
        ``extra.<name>[.<k>]``.

        Raises:
            OptionalDependencyError: pandas is not installed (``pip install "coop_qp[frames]"``).
        """
        from coop_qp.simulation.log_formats import import_pandas

        return import_pandas().DataFrame(self.columns())

    def columns(self) -> dict[str, np.ndarray]:
        """The per-tick columns of :meth:`to_frame`, in order; each (T,) float64."""
        from coop_qp.simulation.log_formats import WRENCH_AXES, pose_columns

        cols: dict[str, np.ndarray] = {"t": self.t}
        for arm, q, qd, tau in zip(self.arms, self.q, self.qd, self.tau, strict=True):
            for name, series in (("q", q), ("qd", qd), ("tau", tau)):
                cols.update({f"{arm.name}.{name}{j}": series[:, j] for j in range(series.shape[1])})
        cols.update(pose_columns("object", self.object_pose))
        cols.update(pose_columns("desired", self.desired_pose))
        for i, arm in enumerate(self.arms):
            for part, wrenches in (
                ("", self.grasp_wrenches),
                ("internal.", self.internal_wrenches),
            ):
                cols.update(
                    {f"{arm.name}.{part}{c}": wrenches[:, i, k] for k, c in enumerate(WRENCH_AXES)}
                )
        cols["tick_time_s"] = self.tick_time
        for name, series in sorted(self.extra.items()):
            arr = np.asarray(series)
            if arr.dtype.kind not in "fiub":
                continue  # not a number per tick: it has no column
            if arr.ndim == 1:
                cols[f"extra.{name}"] = arr
            else:
                flat = arr.reshape(arr.shape[0], -1)
                cols.update({f"extra.{name}.{k}": flat[:, k] for k in range(flat.shape[1])})
        return {k: np.ascontiguousarray(v, dtype=float) for k, v in cols.items()}

    def _export_header(self) -> dict[str, Any]:
        """What a Parquet or MCAP file stores beside the series: names, status, provenance."""
        return {
            "task": self.task,
            "controller": self.controller,
            "allocator": self.allocator,
            "status": self.status,
            "arms": [{"name": a.name, "model": a.model} for a in self.arms],
            "object_mass": self.object_mass,
            "provenance": self.provenance,
            **self._path_header(),
        }

    def _path_header(self) -> dict[str, Any]:
        """Which path computed the ticks (saved in every format's header)."""
        return {
            "fast_path": self.fast_path,
            "fast_path_refusal": self.fast_path_refusal,
            "reference_ticks": self.reference_ticks,
        }

    @staticmethod
    def save_path(path: str | Path) -> Path:
        """The file :meth:`save` writes for ``path``: ``.npz``, ``.parquet`` and ``.mcap`` kept,
        a device or FIFO such as ``/dev/null`` kept as it is, any other suffix made ``.npz``."""
        from coop_qp.simulation.log_formats import SAVE_FORMATS

        path = Path(path)
        if path.suffix in SAVE_FORMATS or is_stream(path):
            return path
        return path.with_suffix(".npz")

    def save(self, path: str | Path) -> Path:
        """Write the log to ``path``; returns the path written (see :meth:`save_path`).

        ``.npz`` is the full log, read back by :meth:`load` and ``coop-qp replay``;
        ``.parquet`` the table of :meth:`to_frame` (the header, provenance included, as JSON
        in the schema metadata ``coop_qp``); ``.mcap`` the poses, joint states and wrenches
        with Foxglove's schemas (:mod:`coop_qp.simulation.log_formats`). The file is written
        beside under a temporary name and renamed into place, so an interrupted save leaves
        the previous file (or none), never a truncated one.

        Raises:
            OptionalDependencyError: ``.parquet`` or ``.mcap`` without their libraries
                (``pip install "coop_qp[logs]"``).
            RunLogError: ``.mcap``, whose joint names come from the robot files, and a robot
                file that no longer matches the log.
        """
        path = self.save_path(path_arg(path, "path"))
        if path.suffix == ".parquet":
            from coop_qp.simulation.log_formats import write_parquet

            return write_parquet(self.columns(), self._export_header(), path)
        if path.suffix == ".mcap":
            from coop_qp.simulation.log_formats import McapArm, check_save_format, write_mcap

            check_save_format(path)
            arms = [
                McapArm(a.name, robot.joint_names, a.grasp, q, qd, tau, self.grasp_wrenches[:, i])
                for i, (a, robot, q, qd, tau) in enumerate(
                    zip(self.arms, self.robots(), self.q, self.qd, self.tau, strict=True)
                )
            ]
            meta = self._export_header()
            return write_mcap(path, self.t, self.object_pose, self.desired_pose, arms, meta)
        header: dict[str, Any] = {
            "task": self.task,
            "controller": self.controller,
            "allocator": self.allocator,
            "status": self.status,
            "object_mass": self.object_mass,
            "arms": [{"name": a.name, "model": a.model} for a in self.arms],
            "extra": sorted(self.extra),
            "provenance": self.provenance,
            "perturbations": self.perturbations,
            **self._path_header(),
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
            if a.position_lower is not None and a.position_upper is not None:
                arrays[f"arm{i}_position_lower"] = a.position_lower
                arrays[f"arm{i}_position_upper"] = a.position_upper
            arrays[f"arm{i}_q"] = self.q[i]
            arrays[f"arm{i}_qd"] = self.qd[i]
            arrays[f"arm{i}_tau"] = self.tau[i]
        for k, v in self.extra.items():
            arrays[f"extra_{k}"] = v
        with atomic_path(path) as tmp, open(tmp, "wb") as f:
            np.savez_compressed(f, **arrays)  # type: ignore[arg-type]
        return path

    @classmethod
    def load(cls, path: str | Path) -> RunLog:
        """Read and check a log written by :meth:`save`.

        Raises:
            RunLogError: the file is missing, a folder, not a run log (truncated,
                corrupted, another kind of file), lacks a field, or holds arrays of the
                wrong shape or non-finite states; the message names the file and the problem.
        """
        path = path_arg(path, "path")
        if not path.exists():
            raise RunLogError(path, "no such file.")
        if path.is_dir():
            raise RunLogError(path, "is a folder, not a run log (.npz) file.")
        try:
            with np.load(path, allow_pickle=False) as z:
                log = _read(z)
                _check(log)
                log.source = path
        except RunLogError as exc:
            raise RunLogError(path, exc.problem) from exc
        except (
            KeyError,
            OSError,
            EOFError,
            ValueError,
            TypeError,
            IndexError,
            AttributeError,
            zipfile.BadZipFile,
            zlib.error,
            MemoryError,
            RecursionError,
        ) as exc:
            raise RunLogError(
                path,
                f"cannot be read ({type(exc).__name__}: {exc}); it is truncated, corrupted or "
                f"not a run log saved by 'coop-qp run --save'.",
            ) from exc
        return log


def _bad(problem: str) -> RunLogError:
    return RunLogError("", problem)


def _claimed_shape(z: Any, key: str) -> tuple[int, ...]:
    """The shape an array's ``.npy`` header claims, read before the array is."""
    with z.zip.open(f"{key}.npy") as f:
        version = np.lib.format.read_magic(f)
        if version == (1, 0):
            shape, _, _ = np.lib.format.read_array_header_1_0(f)
        else:
            shape, _, _ = np.lib.format.read_array_header_2_0(f)
    return tuple(int(d) for d in shape)


def _get(z: Any, key: str) -> np.ndarray:
    if key not in z.files:
        raise _bad(f"lacks the array '{key}'; it is not a complete coop_qp run log.")
    problem = array_too_large(_claimed_shape(z, key))
    if problem is not None:
        raise _bad(f"'{key}' {problem}.")
    return np.asarray(z[key])


# The pads' series (coop_qp.simulation.contact_monitor): shape after (ticks, arms).
_CONTACT_SHAPES: dict[str, tuple[int | None, ...]] = {
    "contact_slip_m": (),
    "contact_slip_rad": (),
    "contact_margin": (),
    "contact_normal_force": (),
    "contact_penetration": (),
    "contact_pyramid_friction": (),
    "contact_frame": (4, 4),
    "contact_points": (None, 6),
}


# What the pads' metrics read (coop_qp.metrics): all four, or none.
_PAD_METRIC_SERIES = (
    "contact_slip_m",
    "contact_slip_rad",
    "contact_margin",
    "contact_normal_force",
)


def _extra(z: Any, k: str, T: int, n: int) -> np.ndarray:
    """The extra series ``k``: numbers, one row per tick; the pads' series and ``alpha``
    have their shapes (NaN allowed: an arm without a pad), other series are the
    controller's own."""
    arr = _get(z, f"extra_{k}")
    if arr.dtype.kind not in "biuf":
        raise _bad(f"'extra_{k}' holds {arr.dtype} values, not numbers.")
    if arr.ndim < 1 or arr.shape[0] != T:
        raise _bad(f"'extra_{k}' has shape {arr.shape}, expected ({T}, ...).")
    tail = _CONTACT_SHAPES.get(k, () if k == "alpha" else None)
    if tail is not None:
        want = (T, n, *tail)
        if arr.ndim != len(want) or any(
            w is not None and m != w for m, w in zip(arr.shape, want, strict=True)
        ):
            shown = ", ".join("*" if w is None else str(w) for w in want)
            raise _bad(f"'extra_{k}' has shape {arr.shape}, expected ({shown}).")
        if np.any(np.isinf(arr)):
            raise _bad(f"'extra_{k}' holds infinite values.")
    return arr


def _array(z: Any, key: str, shape: tuple[int | None, ...], finite: bool = True) -> np.ndarray:
    """``z[key]`` as a float array of ``shape`` (None: any size), finite unless told."""
    arr = _get(z, key)
    if arr.dtype.kind not in "fiu":
        raise _bad(f"'{key}' holds {arr.dtype} values, not numbers.")
    arr = arr.astype(float)
    if arr.ndim != len(shape) or any(
        n is not None and m != n for m, n in zip(arr.shape, shape, strict=True)
    ):
        dims = ["*" if n is None else str(n) for n in shape]
        want = f"({dims[0]},)" if len(dims) == 1 else f"({', '.join(dims)})"
        raise _bad(f"'{key}' has shape {arr.shape}, expected {want}.")
    if finite and not np.all(np.isfinite(arr)):
        raise _bad(f"'{key}' holds non-finite values (NaN or inf).")
    return arr


def _read(z: Any) -> RunLog:
    """A :class:`RunLog` from an open npz, every array checked for shape."""
    header = json.loads(str(_get(z, "header")[()]))
    if not isinstance(header, dict):
        raise _bad("its header is not a table.")
    for key, tp in (
        ("task", str),
        ("controller", str),
        ("allocator", str),
        ("status", str),
        ("object_mass", int | float),
        ("arms", list),
        ("extra", list),
    ):
        if not isinstance(header.get(key), tp):
            raise _bad(f"its header lacks '{key}' or has a {type(header.get(key)).__name__}.")
    t = _array(z, "t", (None,))
    T = t.shape[0]
    if T == 0:
        raise _bad(f"has no ticks (the run stopped before its first one: {header['status']}).")
    if T > MAX_TICKS:
        raise _bad(f"has {T:,} ticks, more than the {MAX_TICKS:,} of the longest run.")
    if np.any(np.diff(t) <= 0):
        raise _bad("its times 't' do not increase.")
    if t[-1] - t[0] > MAX_TICK_S * T:
        raise _bad(
            f"its times 't' span {t[-1] - t[0]:.3g} s over {T} ticks, more than "
            f"{MAX_TICK_S:g} s a tick: not the times of a run."
        )
    n = len(header["arms"])
    if n < 1:
        raise _bad("has no arms.")
    arms = []
    q, qd, tau = [], [], []
    for i, a in enumerate(header["arms"]):
        if not (isinstance(a, dict) and isinstance(a.get("name"), str)):
            raise _bad(f"arm {i} of its header has no name.")
        if not isinstance(a.get("model"), str):
            raise _bad(f"arm {i} of its header has no robot model.")
        limit = _array(z, f"arm{i}_torque_limit", (None,))
        nv = limit.shape[0]
        qi = _array(z, f"arm{i}_q", (T, nv))
        if np.any(limit <= 0):
            raise _bad(f"'arm{i}_torque_limit' must be positive, got {limit}.")
        lower = upper = None
        if f"arm{i}_position_lower" in z.files:
            lower = _array(z, f"arm{i}_position_lower", (nv,), finite=False)
            upper = _array(z, f"arm{i}_position_upper", (nv,), finite=False)
        arms.append(
            ArmRecord(
                name=a["name"],
                model=a["model"],
                base=_array(z, f"arm{i}_base", (4, 4)),
                grasp=_array(z, f"arm{i}_grasp", (4, 4)),
                torque_limit=limit,
                position_lower=lower,
                position_upper=upper,
            )
        )
        q.append(qi)
        qd.append(_array(z, f"arm{i}_qd", (T, nv)))
        tau.append(_array(z, f"arm{i}_tau", (T, nv)))
    extra = {}
    for k in header["extra"]:
        if not isinstance(k, str):
            raise _bad(f"its header names an extra series {k!r} that is not a string.")
        extra[k] = _extra(z, k, T, n)
    present = [k for k in _PAD_METRIC_SERIES if k in extra]
    if present and len(present) < len(_PAD_METRIC_SERIES):
        missing = [k for k in _PAD_METRIC_SERIES if k not in extra]
        raise _bad(f"has the pad series {present} without {missing}; the metrics need all four.")
    size = _array(z, "object_size", (3,))
    if np.any(size <= 0):
        raise _bad(f"'object_size' must be positive, got {size}.")
    mass = float(header["object_mass"])
    if not (np.isfinite(mass) and mass > 0):
        raise _bad(f"its object mass must be positive and finite, got {mass}.")
    provenance = header.get("provenance", {})
    perturbations = header.get("perturbations", {})
    if not isinstance(perturbations, dict):
        raise _bad(f"its 'perturbations' header is a {type(perturbations).__name__}, not a table.")
    if perturbations and not (
        isinstance(perturbations.get("params"), dict)
        and isinstance(perturbations.get("seed"), int)
        and not isinstance(perturbations.get("seed"), bool)
        and isinstance(perturbations.get("drawn"), dict)
    ):
        raise _bad(
            "its 'perturbations' header lacks 'params' (a table), 'seed' (an integer) or "
            "'drawn' (a table): it was not written by coop_qp."
        )
    fast_path, refusal, reference_ticks = _path_fields(header)
    return RunLog(
        task=header["task"],
        controller=header["controller"],
        allocator=header["allocator"],
        status=header["status"],
        arms=arms,
        object_size=size,
        object_mass=mass,
        object_com=_array(z, "object_com", (3,)),
        t=t,
        q=q,
        qd=qd,
        tau=tau,
        object_pose=_array(z, "object_pose", (T, 4, 4)),
        desired_pose=_array(z, "desired_pose", (T, 4, 4)),
        grasp_wrenches=_array(z, "grasp_wrenches", (T, n, 6)),
        internal_wrenches=_array(z, "internal_wrenches", (T, n, 6)),
        tick_time=_array(z, "tick_time", (T,)),
        extra=extra,
        object_inertia=(
            _array(z, "object_inertia", (3, 3)) if "object_inertia" in z.files else None
        ),
        provenance=provenance if isinstance(provenance, dict) else {},
        perturbations=perturbations,
        fast_path=fast_path,
        fast_path_refusal=refusal,
        reference_ticks=reference_ticks,
    )


PATH_NOT_RECORDED = "not recorded (the log was saved before runs recorded their path)"
"""The ``fast_path_refusal`` of a loaded log whose header has no ``fast_path``."""


def _path_fields(header: dict[str, Any]) -> tuple[str | None, str | None, int]:
    """``fast_path``, ``fast_path_refusal``, ``reference_ticks`` of a header, checked (a log
    saved before they were recorded: None, :data:`PATH_NOT_RECORDED`, 0)."""
    if "fast_path" not in header:
        return None, PATH_NOT_RECORDED, 0
    fast_path, refusal = header["fast_path"], header.get("fast_path_refusal")
    ticks = header.get("reference_ticks")
    for key, value in (("fast_path", fast_path), ("fast_path_refusal", refusal)):
        if not (value is None or isinstance(value, str)):
            raise _bad(f"its header's '{key}' is a {type(value).__name__}, not text or null.")
    if not (isinstance(ticks, int) and not isinstance(ticks, bool) and ticks >= 0):
        raise _bad(f"its header's 'reference_ticks' must be a count (0 or more), got {ticks!r}.")
    return fast_path, refusal, ticks


def _check(log: RunLog) -> None:
    """Poses must be rigid transforms (a bit flip in a float can keep it finite)."""
    named = [("object_pose", log.object_pose), ("desired_pose", log.desired_pose)]
    for i, a in enumerate(log.arms):
        named += [(f"arm{i}_base", a.base[None]), (f"arm{i}_grasp", a.grasp[None])]
    for key, poses in named:
        R = poses[:, :3, :3]
        err = np.abs(np.einsum("tij,tkj->tik", R, R) - np.eye(3)).max()
        if err > 1e-6 or np.abs(poses[:, 3, :] - [0, 0, 0, 1]).max() > 1e-9:
            raise _bad(f"'{key}' holds matrices that are not rigid transforms (error {err:.3g}).")
