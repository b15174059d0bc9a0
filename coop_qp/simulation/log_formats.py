"""A run log in the formats other tools read: a per-tick table, Parquet and MCAP.

``RunLog.columns()`` names the per-tick columns; ``RunLog.to_frame()`` (pandas) and
``--save RUN.parquet`` (:func:`write_parquet`) write them, ``--save RUN.mcap``
(:func:`write_mcap`) the same poses, joint states and wrenches as messages. This module
encodes arrays and knows nothing of the run log (which imports it).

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
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from coop_qp.exceptions import OptionalDependencyError
from coop_qp.outputs import atomic_path

SAVE_FORMATS = (".npz", ".parquet", ".mcap")
_LOGS_EXTRA = 'pip install "coop_qp[logs]"'


WRENCH_AXES = ("fx", "fy", "fz", "mx", "my", "mz")


def pose_columns(prefix: str, poses: np.ndarray) -> dict[str, np.ndarray]:
    """Position [m] and unit quaternion (w, x, y, z) of (T, 4, 4) placements."""
    xyzw = Rotation.from_matrix(poses[:, :3, :3]).as_quat() if len(poses) else np.zeros((0, 4))
    cols = {f"{prefix}.{a}": poses[:, k, 3] for k, a in enumerate("xyz")}
    cols.update({f"{prefix}.q{a}": xyzw[:, k] for k, a in ((3, "w"), (0, "x"), (1, "y"), (2, "z"))})
    return cols


def import_pandas() -> Any:
    """pandas, for ``to_frame()`` (imported only when asked for).

    Raises:
        OptionalDependencyError: pandas is not installed; names the ``frames`` extra.
    """
    try:
        import pandas
    except ImportError as exc:
        raise OptionalDependencyError(
            'to_frame() needs pandas: pip install "coop_qp[frames]"'
        ) from exc
    return pandas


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


def write_parquet(columns: dict[str, np.ndarray], header: dict[str, Any], path: Path) -> Path:
    """Write a per-tick table to a Parquet file (atomically); ``header`` goes to its schema
    metadata under ``coop_qp`` (JSON).

    Raises:
        OptionalDependencyError: pyarrow is not installed.
    """
    check_save_format(path)
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.table(columns)
    meta = {b"coop_qp": json.dumps(header, allow_nan=True).encode("utf-8")}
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


def _object(properties: dict[str, Any]) -> dict[str, Any]:
    """A JSON-Schema object whose every property is required (as in Foxglove's schemas)."""
    return {"type": "object", "properties": properties, "required": list(properties)}


def _schema(title: str, properties: dict[str, Any]) -> bytes:
    return json.dumps({"title": title, **_object(properties)}).encode()


# The layouts of Foxglove's published JSON schemas (foxglove.Vector3, Quaternion, Pose, time).
_NUM = {"type": "number"}
_VEC = _object({"x": _NUM, "y": _NUM, "z": _NUM})
_QUAT = _object({"x": _NUM, "y": _NUM, "z": _NUM, "w": _NUM})
_TIME = {
    "type": "object",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
    },
}
_POSE = _object({"position": _VEC, "orientation": _QUAT})
_STR = {"type": "string"}
_NUMS = {"type": "array", "items": _NUM}
_TRANSFORM = _object(
    {
        "timestamp": _TIME,
        "parent_frame_id": _STR,
        "child_frame_id": _STR,
        "translation": _VEC,
        "rotation": _QUAT,
    }
)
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


@dataclass(frozen=True)
class McapArm:
    """One arm's series for :func:`write_mcap`.

    Attributes:
        name: the arm's name (its topics are ``/<name>/...``).
        joint_names: the URDF's names of its actuated joints.
        grasp: (4, 4) its grasp (hand) frame in the object frame.
        q, qd, tau: (T, n) [rad], [rad/s], [N m].
        wrench: (T, 6) the wrench its grasp applies to the object [N; N m], world axes,
            moments about the grasp point.
    """

    name: str
    joint_names: list[str]
    grasp: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    wrench: np.ndarray


def _messages(
    t: np.ndarray, object_pose: np.ndarray, desired_pose: np.ndarray, arms: Sequence[McapArm]
) -> Iterator[tuple[str, int, dict[str, Any]]]:
    """(topic, time [ns], message) of every channel, tick by tick."""
    obj_q = Rotation.from_matrix(object_pose[:, :3, :3]).as_quat()
    des_q = Rotation.from_matrix(desired_pose[:, :3, :3]).as_quat()
    grasp_q = [Rotation.from_matrix(a.grasp[:3, :3]).as_quat() for a in arms]
    points = [object_pose[:, :3, 3] + object_pose[:, :3, :3] @ a.grasp[:3, 3] for a in arms]
    for k, time in enumerate(t):
        ns = int(round(float(time) * 1e9))
        stamp = _time(float(time))
        transforms = [
            {
                "timestamp": stamp,
                "parent_frame_id": "world",
                "child_frame_id": child,
                "translation": _vec(pose[k, :3, 3]),
                "rotation": _quat(quat[k]),
            }
            for child, pose, quat in (
                ("object", object_pose, obj_q),
                ("object_desired", desired_pose, des_q),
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
            for i, a in enumerate(arms)
        ]
        yield "/tf", ns, {"transforms": transforms}
        for topic, pose, quat in (
            ("/object/pose", object_pose, obj_q),
            ("/object/desired_pose", desired_pose, des_q),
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
        for i, a in enumerate(arms):
            yield (
                f"/{a.name}/joint_states",
                ns,
                {
                    "timestamp": stamp,
                    "name": a.joint_names,
                    "position": a.q[k].tolist(),
                    "velocity": a.qd[k].tolist(),
                    "effort": a.tau[k].tolist(),
                },
            )
            w = a.wrench[k]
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


def topic_schemas(arm_names: Sequence[str]) -> dict[str, str]:
    """The MCAP channels of a run with these arms and their schema names (module docstring)."""
    topics = {
        "/tf": "foxglove.FrameTransforms",
        "/object/pose": "foxglove.PoseInFrame",
        "/object/desired_pose": "foxglove.PoseInFrame",
    }
    for name in arm_names:
        topics[f"/{name}/joint_states"] = "coop_qp.JointState"
        topics[f"/{name}/wrench"] = "coop_qp.Wrench"
    return topics


def write_mcap(
    path: Path,
    t: np.ndarray,
    object_pose: np.ndarray,
    desired_pose: np.ndarray,
    arms: Sequence[McapArm],
    header: dict[str, Any],
) -> Path:
    """Write a run as an MCAP file (atomically) with Foxglove's JSON schemas.

    Args:
        path: the file.
        t: (T,) time [s]; object_pose, desired_pose: (T, 4, 4) world placements.
        arms: each arm's series.
        header: stored as the metadata record ``coop_qp`` (each value as JSON).

    Raises:
        OptionalDependencyError: the ``mcap`` package is not installed.
    """
    check_save_format(path)
    from mcap.writer import CompressionType, Writer

    from coop_qp.version import __version__

    messages = _messages(t, object_pose, desired_pose, arms)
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
            for topic, schema in topic_schemas([a.name for a in arms]).items()
        }
        for sequence, (topic, ns, message) in enumerate(messages):
            writer.add_message(
                channel_id=channels[topic],
                log_time=ns,
                publish_time=ns,
                data=json.dumps(message).encode("utf-8"),
                sequence=sequence,
            )
        writer.add_metadata("coop_qp", {k: json.dumps(v) for k, v in header.items()})
        writer.finish()
    return path
