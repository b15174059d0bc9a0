"""A run log as a per-tick table, a Parquet file (pandas and polars) and an MCAP file (Foxglove
schemas), each read back by its own library and checked against the log."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from coop_qp.api import run
from coop_qp.exceptions import OptionalDependencyError
from coop_qp.simulation.log import RunLog
from coop_qp.simulation.log_formats import check_save_format

pd = pytest.importorskip("pandas")


@pytest.fixture(scope="module")
def log() -> RunLog:
    return run("two_panda_box", duration=0.05).log


def _quaternion_matrix(w: float, x: float, y: float, z: float) -> np.ndarray:
    return pin.Quaternion(w, x, y, z).matrix()


def test_to_frame_has_one_named_row_per_tick(log: RunLog) -> None:
    """to_frame() has one row per tick, columns left.q3, object.x, right.fz, ... equal to the
    log's arrays, and quaternions that rebuild the logged rotation matrices."""
    frame = log.to_frame()
    assert len(frame) == log.ticks == 50
    np.testing.assert_array_equal(frame["t"], log.t)
    np.testing.assert_array_equal(frame["left.q3"], log.q[0][:, 3])
    np.testing.assert_array_equal(frame["right.qd6"], log.qd[1][:, 6])
    np.testing.assert_array_equal(frame["left.tau0"], log.tau[0][:, 0])
    np.testing.assert_array_equal(frame["object.x"], log.object_pose[:, 0, 3])
    np.testing.assert_array_equal(frame["desired.z"], log.desired_pose[:, 2, 3])
    np.testing.assert_array_equal(frame["right.fz"], log.grasp_wrenches[:, 1, 2])
    np.testing.assert_array_equal(frame["left.internal.my"], log.internal_wrenches[:, 0, 4])
    np.testing.assert_array_equal(frame["tick_time_s"], log.tick_time)
    np.testing.assert_array_equal(frame["extra.alpha.1"], log.extra["alpha"][:, 1])
    for k in (0, 25, 49):
        row = frame.iloc[k]
        R = _quaternion_matrix(*(row[f"object.q{a}"] for a in "wxyz"))
        np.testing.assert_allclose(R, log.object_pose[k, :3, :3], atol=1e-12)
    assert not any(c.startswith("left.q7") for c in frame.columns)  # a Panda has 7 joints
    assert frame.columns[0] == "t" and list(frame.columns) == list(log.columns())


def test_parquet_reads_back_in_pandas_and_polars(log: RunLog, tmp_path: Path) -> None:
    """--save RUN.parquet writes the frame: pandas and polars read the same values, and the
    schema metadata holds the task, the strategy and the provenance."""
    pl = pytest.importorskip("polars")
    pq = pytest.importorskip("pyarrow.parquet")
    path = log.save(tmp_path / "run.parquet")
    assert path == tmp_path / "run.parquet" and not list(tmp_path.glob(".*.tmp"))
    expected = log.to_frame()
    pd.testing.assert_frame_equal(pd.read_parquet(path), expected)
    back = pl.read_parquet(path)
    assert back.columns == list(expected.columns) and back.height == log.ticks
    np.testing.assert_array_equal(back["left.q3"].to_numpy(), log.q[0][:, 3])
    np.testing.assert_array_equal(back["object.qw"].to_numpy(), expected["object.qw"].to_numpy())
    meta = json.loads(pq.read_schema(path).metadata[b"coop_qp"])
    assert meta["task"] == "two_panda_box" and meta["allocator"] == "alpha"
    assert meta["arms"] == [{"name": "left", "model": "panda"}, {"name": "right", "model": "panda"}]
    assert meta["provenance"]["dt"] == 0.001


def test_mcap_reads_back_with_foxglove_schemas(log: RunLog, tmp_path: Path) -> None:
    """--save RUN.mcap: the mcap reader finds every channel with its schema, one message per
    tick at the simulation time, and poses, joint states and wrenches equal to the log."""
    reader_module = pytest.importorskip("mcap.reader")
    path = log.save(tmp_path / "run.mcap")
    with open(path, "rb") as f:
        reader = reader_module.make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        schemas = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
        assert {t: s.name for t, s in schemas.items()} == {
            "/tf": "foxglove.FrameTransforms",
            "/object/pose": "foxglove.PoseInFrame",
            "/object/desired_pose": "foxglove.PoseInFrame",
            "/left/joint_states": "coop_qp.JointState",
            "/right/joint_states": "coop_qp.JointState",
            "/left/wrench": "coop_qp.Wrench",
            "/right/wrench": "coop_qp.Wrench",
        }
        assert all(s.encoding == "jsonschema" for s in schemas.values())
        assert all(c.message_encoding == "json" for c in summary.channels.values())
        messages: dict[str, list[tuple[int, dict]]] = {}
        for _, channel, message in reader.iter_messages():
            messages.setdefault(channel.topic, []).append(
                (message.log_time, json.loads(message.data))
            )
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    jsonschema = pytest.importorskip("jsonschema")
    for topic, schema in schemas.items():  # every message fits the schema the file carries
        for _, msg in messages[topic][:: log.ticks // 5]:
            jsonschema.validate(msg, json.loads(schema.data))
    assert {t: len(m) for t, m in messages.items()} == dict.fromkeys(schemas, log.ticks)
    times = np.array([ns for ns, _ in messages["/object/pose"]]) * 1e-9
    np.testing.assert_allclose(times, log.t, atol=1e-9)
    names = [f"panda_joint{j}" for j in range(1, 8)]  # the Panda URDF's joints
    for k in (0, 17, 49):
        _, pose = messages["/object/pose"][k]
        assert pose["frame_id"] == "world"
        p, o = pose["pose"]["position"], pose["pose"]["orientation"]
        np.testing.assert_allclose([p["x"], p["y"], p["z"]], log.object_pose[k, :3, 3], atol=0)
        R = _quaternion_matrix(o["w"], o["x"], o["y"], o["z"])
        np.testing.assert_allclose(R, log.object_pose[k, :3, :3], atol=1e-12)
        stamp = pose["timestamp"]
        assert abs(stamp["sec"] + 1e-9 * stamp["nsec"] - log.t[k]) < 1e-9
        _, tf = messages["/tf"][k]
        frames = {x["child_frame_id"]: x for x in tf["transforms"]}
        assert set(frames) == {"object", "object_desired", "left_grasp", "right_grasp"}
        d = frames["object_desired"]["translation"]
        np.testing.assert_allclose([d["x"], d["y"], d["z"]], log.desired_pose[k, :3, 3], atol=0)
        for i, arm in enumerate(("left", "right")):
            _, js = messages[f"/{arm}/joint_states"][k]
            assert js["name"] == names
            np.testing.assert_array_equal(js["position"], log.q[i][k])
            np.testing.assert_array_equal(js["velocity"], log.qd[i][k])
            np.testing.assert_array_equal(js["effort"], log.tau[i][k])
            _, w = messages[f"/{arm}/wrench"][k]
            np.testing.assert_array_equal(
                [w["force"][a] for a in "xyz"] + [w["torque"][a] for a in "xyz"],
                log.grasp_wrenches[k, i],
            )
            grasp = log.object_pose[k] @ log.arms[i].grasp  # the hand frame in the world
            np.testing.assert_allclose([w["point"][a] for a in "xyz"], grasp[:3, 3], atol=1e-12)
    assert json.loads(metadata["coop_qp"]["task"]) == "two_panda_box"
    assert json.loads(metadata["coop_qp"]["provenance"])["allocator"] == "alpha"


def test_missing_writer_is_named_with_its_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without pyarrow (or mcap) the save says which package and extra to install; .npz needs
    neither."""
    monkeypatch.setitem(sys.modules, "pyarrow", None)
    monkeypatch.setitem(sys.modules, "mcap", None)
    with pytest.raises(OptionalDependencyError) as exc:
        check_save_format("run.parquet")
    assert str(exc.value) == (
        "saving a run log as .parquet needs the package 'pyarrow': pip install \"coop_qp[logs]\""
    )
    with pytest.raises(OptionalDependencyError, match=r"as \.mcap needs the package 'mcap'"):
        check_save_format(Path("out") / "run.mcap")
    check_save_format("run.npz")


def test_save_path_keeps_the_three_formats() -> None:
    """save_path keeps .npz, .parquet and .mcap and makes anything else .npz."""
    assert RunLog.save_path("a.parquet") == Path("a.parquet")
    assert RunLog.save_path("a.mcap") == Path("a.mcap")
    assert RunLog.save_path("a.json") == Path("a.npz")
    assert RunLog.save_path("a") == Path("a.npz")


def test_cli_save_writes_parquet_and_refuses_a_missing_writer_before_the_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """coop-qp run --save RUN.parquet writes the table; without mcap, --save RUN.mcap exits 2
    with the extra named and writes nothing, before simulating."""
    from coop_qp.cli import main

    pytest.importorskip("pyarrow")
    out = tmp_path / "run.parquet"
    assert main(["run", "--duration", "0.02", "--quiet", "--save", str(out)]) == 0
    assert f"run log written to {out}" in capsys.readouterr().out
    assert len(pd.read_parquet(out)) == 20
    monkeypatch.setitem(sys.modules, "mcap", None)
    monkeypatch.setattr("coop_qp.api.run", lambda *a, **k: pytest.fail("the run started"))
    assert main(["run", "--quiet", "--save", str(tmp_path / "run.mcap")]) == 2
    assert capsys.readouterr().err == (
        "coop-qp: error: saving a run log as .mcap needs the package 'mcap': "
        'pip install "coop_qp[logs]"\n'
    )
    assert not (tmp_path / "run.mcap").exists()
