"""A run log in the formats other tools read: a per-tick table, Parquet and MCAP.

:func:`log_columns` is the one place that names the per-tick columns; ``RunLog.to_frame()``
(pandas), ``--save RUN.parquet`` and, for its values, ``--save RUN.mcap`` all read it.

Columns, one row per control tick (``j`` is the joint's index in the arm, from 0; ``arm`` is
the arm's name in the task file, e.g. ``left``):

* ``t`` [s], time since the start of the run; ``tick_time_s`` [s], the controller's wall time.
* ``arm.q<j>`` [rad], ``arm.qd<j>`` [rad/s], ``arm.tau<j>`` [N m] (commanded, before MuJoCo's
  actuator clamping).
* ``object.x``, ``object.y``, ``object.z`` [m] and ``object.qw``, ``object.qx``, ``object.qy``,
  ``object.qz`` (unit quaternion): the object frame measured in MuJoCo, world frame;
  ``desired.*`` the same for the desired object frame.
* ``arm.fx``, ``arm.fy``, ``arm.fz`` [N], ``arm.mx``, ``arm.my``, ``arm.mz`` [N m]: the wrench
  the arm's grasp applies to the object, world axes, moments about the grasp point;
  ``arm.internal.fx`` ... its internal (null-space) part.
* ``extra.<name>`` (or ``extra.<name>.<k>``, flattened in C order): the controller's series
  (load shares ``alpha``, the adaptive controller's ``theta_hat``, ...).

The MCAP file (Foxglove's JSON encoding, schemas as JSON Schema) has these channels:

* ``/tf`` (``foxglove.FrameTransforms``): ``world -> object``, ``world -> object_desired`` and
  ``object -> <arm>_grasp`` (the grasp frames), every tick;
* ``/object/pose``, ``/object/desired_pose`` (``foxglove.PoseInFrame``, frame ``world``);
* ``/<arm>/joint_states`` (``coop_qp.JointState``: the fields of ROS's
  ``sensor_msgs/JointState``: ``name``, ``position`` [rad], ``velocity`` [rad/s], ``effort``
  [N m], the commanded torque);
* ``/<arm>/wrench`` (``coop_qp.Wrench``: ``force`` [N], ``torque`` [N m], world axes, about
  ``point`` [m], the grasp point in the world frame; Foxglove has no wrench schema);

and a metadata record ``coop_qp`` with the task, controller, allocator, status and the
provenance (JSON). Message times are the simulation time (``t`` [s] as nanoseconds).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.spatial.transform import Rotation

from coop_qp.exceptions import OptionalDependencyError
from coop_qp.outputs import atomic_path

if TYPE_CHECKING:
    from coop_qp.simulation.log import RunLog

SAVE_FORMATS = (".npz", ".parquet", ".mcap")
_WRENCH = ("fx", "fy", "fz", "mx", "my", "mz")
_LOGS_EXTRA = 'pip install "coop_qp[logs]"'


def _pose_columns(prefix: str, poses: np.ndarray) -> dict[str, np.ndarray]:
    """Position [m] and unit quaternion (w, x, y, z) of (T, 4, 4) placements."""
    xyzw = Rotation.from_matrix(poses[:, :3, :3]).as_quat() if len(poses) else np.zeros((0, 4))
    cols = {f"{prefix}.{a}": poses[:, k, 3] for k, a in enumerate("xyz")}
    cols.update({f"{prefix}.q{a}": xyzw[:, k] for k, a in ((3, "w"), (0, "x"), (1, "y"), (2, "z"))})
    return cols


def log_columns(log: RunLog) -> dict[str, np.ndarray]:
    """The per-tick columns of a log (module docstring), in order; each (T,) float64."""
    cols: dict[str, np.ndarray] = {"t": log.t}
    for arm, q, qd, tau in zip(log.arms, log.q, log.qd, log.tau, strict=True):
        for name, series in (("q", q), ("qd", qd), ("tau", tau)):
            cols.update({f"{arm.name}.{name}{j}": series[:, j] for j in range(series.shape[1])})
    cols.update(_pose_columns("object", log.object_pose))
    cols.update(_pose_columns("desired", log.desired_pose))
    for i, arm in enumerate(log.arms):
        cols.update({f"{arm.name}.{c}": log.grasp_wrenches[:, i, k] for k, c in enumerate(_WRENCH)})
        cols.update(
            {
                f"{arm.name}.internal.{c}": log.internal_wrenches[:, i, k]
                for k, c in enumerate(_WRENCH)
            }
        )
    cols["tick_time_s"] = log.tick_time
    for name, series in sorted(log.extra.items()):
        arr = np.asarray(series)
        if arr.dtype.kind not in "fiub":
            continue  # not a number per tick: it has no column
        flat = arr.reshape(arr.shape[0], -1)
        if flat.shape[1] == 1 and arr.ndim == 1:
            cols[f"extra.{name}"] = flat[:, 0]
        else:
            cols.update({f"extra.{name}.{k}": flat[:, k] for k in range(flat.shape[1])})
    return {k: np.ascontiguousarray(v, dtype=float) for k, v in cols.items()}


def header(log: RunLog) -> dict[str, Any]:
    """What a Parquet or MCAP file stores beside the series: names, status, provenance."""
    return {
        "task": log.task,
        "controller": log.controller,
        "allocator": log.allocator,
        "status": log.status,
        "arms": [{"name": a.name, "model": a.model} for a in log.arms],
        "object_mass": log.object_mass,
        "provenance": log.provenance,
    }


def check_save_format(path: str | Path) -> None:
    """Check, before a run, that the libraries writing ``path``'s format are installed.

    Raises:
        OptionalDependencyError: ``.parquet`` without pyarrow, ``.mcap`` without mcap; the
            message names the extra to install.
    """
    suffix = Path(path).suffix
    module = {".parquet": "pyarrow", ".mcap": "mcap"}.get(suffix)
    if module is None:
        return
    try:
        __import__(module)
    except ImportError as exc:
        raise OptionalDependencyError(
            f"saving a run log as {suffix} needs the package '{module}': {_LOGS_EXTRA}"
        ) from exc


def write_parquet(log: RunLog, path: Path) -> Path:
    """Write the per-tick table to a Parquet file (atomically); the header is in its schema
    metadata under ``coop_qp`` (JSON).

    Raises:
        OptionalDependencyError: pyarrow is not installed.
    """
    check_save_format(path)
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.table(log_columns(log))
    meta = {b"coop_qp": json.dumps(header(log), allow_nan=True).encode("utf-8")}
    table = table.replace_schema_metadata({**(table.schema.metadata or {}), **meta})
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
    return path


def _time(t: float) -> dict[str, int]:
    ns = int(round(t * 1e9))
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _vec(v: np.ndarray) -> dict[str, float]:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def _quat(xyzw: np.ndarray) -> dict[str, float]:
    return {"x": float(xyzw[0]), "y": float(xyzw[1]), "z": float(xyzw[2]), "w": float(xyzw[3])}


def _schema(title: str, properties: dict[str, Any]) -> bytes:
    return json.dumps({"title": title, "type": "object", "properties": properties}).encode()


_NUM = {"type": "number"}
_VEC = {"type": "object", "properties": {"x": _NUM, "y": _NUM, "z": _NUM}}
_QUAT = {"type": "object", "properties": {"x": _NUM, "y": _NUM, "z": _NUM, "w": _NUM}}
_TIME = {
    "type": "object",
    "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
}
_POSE = {"type": "object", "properties": {"position": _VEC, "orientation": _QUAT}}
_STR = {"type": "string"}
_NUMS = {"type": "array", "items": _NUM}
_TRANSFORM = {
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "parent_frame_id": _STR,
        "child_frame_id": _STR,
        "translation": _VEC,
        "rotation": _QUAT,
    },
}
SCHEMAS: dict[str, bytes] = {
    "foxglove.FrameTransforms": _schema(
        "foxglove.FrameTransforms",
        {"transforms": {"type": "array", "items": _TRANSFORM}},
    ),
    "foxglove.PoseInFrame": _schema(
        "foxglove.PoseInFrame", {"timestamp": _TIME, "frame_id": _STR, "pose": _POSE}
    ),
    "coop_qp.JointState": _schema(
        "coop_qp.JointState",
        {
            "timestamp": _TIME,
            "name": {"type": "array", "items": _STR},
            "position": _NUMS,
            "velocity": _NUMS,
            "effort": _NUMS,
        },
    ),
    "coop_qp.Wrench": _schema(
        "coop_qp.Wrench",
        {"timestamp": _TIME, "frame_id": _STR, "point": _VEC, "force": _VEC, "torque": _VEC},
    ),
}


def _mcap_messages(log: RunLog) -> Iterator[tuple[str, int, dict[str, Any]]]:
    """(topic, time [ns], message) of every channel, tick by tick."""
    robots = log.robots()
    names = [r.joint_names for r in robots]
    obj_q = Rotation.from_matrix(log.object_pose[:, :3, :3]).as_quat()
    des_q = Rotation.from_matrix(log.desired_pose[:, :3, :3]).as_quat()
    grasp_q = [Rotation.from_matrix(a.grasp[:3, :3]).as_quat() for a in log.arms]
    points = [
        log.object_pose[:, :3, 3] + log.object_pose[:, :3, :3] @ a.grasp[:3, 3] for a in log.arms
    ]
    for k, t in enumerate(log.t):
        ns = int(round(float(t) * 1e9))
        stamp = _time(float(t))
        transforms = [
            {
                "timestamp": stamp,
                "parent_frame_id": "world",
                "child_frame_id": child,
                "translation": _vec(pose[k, :3, 3]),
                "rotation": _quat(quat[k]),
            }
            for child, pose, quat in (
                ("object", log.object_pose, obj_q),
                ("object_desired", log.desired_pose, des_q),
            )
        ]
        transforms += [
            {
                "timestamp": stamp,
                "parent_frame_id": "object",
                "child_frame_id": f"{a.name}_grasp",
                "translation": _vec(a.grasp[:3, 3]),
                "rotation": _quat(grasp_q[i]),
            }
            for i, a in enumerate(log.arms)
        ]
        yield "/tf", ns, {"transforms": transforms}
        for topic, pose, quat in (
            ("/object/pose", log.object_pose, obj_q),
            ("/object/desired_pose", log.desired_pose, des_q),
        ):
            yield (
                topic,
                ns,
                {
                    "timestamp": stamp,
                    "frame_id": "world",
                    "pose": {"position": _vec(pose[k, :3, 3]), "orientation": _quat(quat[k])},
                },
            )
        for i, a in enumerate(log.arms):
            yield (
                f"/{a.name}/joint_states",
                ns,
                {
                    "timestamp": stamp,
                    "name": names[i],
                    "position": log.q[i][k].tolist(),
                    "velocity": log.qd[i][k].tolist(),
                    "effort": log.tau[i][k].tolist(),
                },
            )
            w = log.grasp_wrenches[k, i]
            yield (
                f"/{a.name}/wrench",
                ns,
                {
                    "timestamp": stamp,
                    "frame_id": "world",
                    "point": _vec(points[i][k]),
                    "force": _vec(w[:3]),
                    "torque": _vec(w[3:]),
                },
            )


def topic_schemas(log: RunLog) -> dict[str, str]:
    """The MCAP channels of a log and their schema names (module docstring)."""
    topics = {
        "/tf": "foxglove.FrameTransforms",
        "/object/pose": "foxglove.PoseInFrame",
        "/object/desired_pose": "foxglove.PoseInFrame",
    }
    for a in log.arms:
        topics[f"/{a.name}/joint_states"] = "coop_qp.JointState"
        topics[f"/{a.name}/wrench"] = "coop_qp.Wrench"
    return topics


def write_mcap(log: RunLog, path: Path) -> Path:
    """Write the log as an MCAP file (atomically) with Foxglove's JSON schemas.

    Raises:
        OptionalDependencyError: the ``mcap`` package is not installed.
        RunLogError: an arm's robot file no longer matches the log (its joint names are
            read from it).
    """
    check_save_format(path)
    from mcap.writer import CompressionType, Writer

    from coop_qp.version import __version__

    messages = _mcap_messages(log)
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        writer = Writer(f, compression=CompressionType.ZSTD)
        writer.start(profile="", library=f"coop_qp {__version__}")
        schema_ids = {
            name: writer.register_schema(name=name, encoding="jsonschema", data=data)
            for name, data in SCHEMAS.items()
        }
        channels = {
            topic: writer.register_channel(
                topic=topic, message_encoding="json", schema_id=schema_ids[schema]
            )
            for topic, schema in topic_schemas(log).items()
        }
        for sequence, (topic, ns, message) in enumerate(messages):
            writer.add_message(
                channel_id=channels[topic],
                log_time=ns,
                publish_time=ns,
                data=json.dumps(message).encode("utf-8"),
                sequence=sequence,
            )
        writer.add_metadata("coop_qp", {k: json.dumps(v) for k, v in header(log).items()})
        writer.finish()
    return path
