"""Tests of coop_qp.visualization: meshes, placements, arrows, colours, replay page, live viewer."""

from __future__ import annotations

import base64
import json
import math
import re
import struct
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from coop_qp.arms.catalog import parse_definition
from coop_qp.arms.packages import collision_geometry
from coop_qp.arms.robot import Robot
from coop_qp.exceptions import OptionalDependencyError, RobotDataError
from coop_qp.simulation.log import RunLog
from coop_qp.simulation.mujoco_scene import arm_spec
from coop_qp.simulation.observer import feed_log
from coop_qp.spatial import se3
from coop_qp.visualization import (
    LiveViewer,
    SceneStyle,
    TeamScene,
    ViewState,
    demo_log,
    frame_count,
    frame_ticks,
    log_frames,
    nice_force_scale,
    render_html,
    torque_ratio_colours,
)
from coop_qp.visualization._meshcat import require_meshcat
from coop_qp.visualization.animation import animation_command
from coop_qp.visualization.arm_visual import ArmVisual
from coop_qp.visualization.arrows import ArrowShape, arrow_pose, rotation_onto
from coop_qp.visualization.meshes import ShapeKind, geometry_shapes, load_stl

MISSING_MESHCAT = (
    "the live viewer needs the optional dependency 'meshcat', which is not installed. "
    'Install it with: pip install "coop_qp[viewer]" (or pip install meshcat)'
)


@pytest.fixture(scope="module")
def log() -> RunLog:
    """A 0.5 s synthetic two-Panda run (the demo), shared by the tests of this module."""
    return demo_log(duration=0.5)


def _page_data(page: str) -> tuple[list[bytes], list[dict]]:
    """Blobs and commands of a replay page, decoded here independently of its script."""
    blobs = re.search(r'id="coop-qp-blobs">(.*?)</script>', page, re.S)
    cmds = re.search(r'id="coop-qp-commands">(.*?)</script>', page, re.S)
    assert blobs and cmds
    return [base64.b64decode(s) for s in json.loads(blobs.group(1))], json.loads(cmds.group(1))


# --- optional dependency --------------------------------------------------------------------


def test_import_does_not_need_meshcat() -> None:
    """Importing coop_qp.visualization (and building a scene) neither needs nor imports meshcat."""
    code = (
        "import sys; sys.modules['meshcat'] = None\n"
        "import coop_qp, coop_qp.visualization as v\n"
        "from coop_qp.arms.robot import Robot\n"
        "s = v.TeamScene([Robot('panda')], [0.2, 0.2, 0.2], [v.demo_log(0.01).arms[0].grasp])\n"
        "assert 'umsgpack' not in sys.modules\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().endswith("ok")


def test_missing_meshcat_names_pip_install(monkeypatch: pytest.MonkeyPatch, log: RunLog) -> None:
    """Without meshcat, the viewers raise OptionalDependencyError naming the [viewer] extra."""
    monkeypatch.setitem(sys.modules, "meshcat", None)
    with pytest.raises(OptionalDependencyError) as err:
        LiveViewer()
    assert str(err.value) == MISSING_MESHCAT
    with pytest.raises(OptionalDependencyError, match=r'pip install "coop_qp\[viewer\]"'):
        render_html(log)
    with pytest.raises(OptionalDependencyError, match=r"^writing a replay page needs"):
        require_meshcat("writing a replay page")


# --- colours --------------------------------------------------------------------------------


def test_torque_ratio_colours_go_green_yellow_red() -> None:
    """Ratio 0 is green, 0.5 yellow, 1 red; beyond 1 stays red; red rises and green falls."""
    c = torque_ratio_colours([0.0, 0.5, 1.0, 3.0])
    assert c.shape == (4, 3)
    assert c[0, 1] > 0.6 and c[0, 0] < 0.2  # green
    assert c[1, 0] > 0.9 and c[1, 1] > 0.8 and c[1, 2] < 0.1  # yellow
    assert c[2, 0] > 0.85 and c[2, 1] < 0.1  # red
    np.testing.assert_array_equal(c[3], c[2])
    r = np.linspace(0, 1, 101)
    cc = torque_ratio_colours(r)
    assert np.all(np.diff(cc[:, 0][:50]) >= 0) and np.all(np.diff(cc[:, 1][50:]) <= 0)
    assert torque_ratio_colours(np.zeros((2, 7))).shape == (2, 7, 3)
    with pytest.raises(ValueError, match="finite"):
        torque_ratio_colours([np.nan])


# --- arrows ---------------------------------------------------------------------------------


def _tip(pose, shape: ArrowShape) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The cone apex (three.js cone: apex at +height/2 on y) carried through the node matrices."""
    apex = np.array([0.0, 0.5 * shape.head_length, 0.0, 1.0])
    return (pose.group @ pose.head @ apex)[:3]


def _base(pose) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The bottom centre of the unit shaft cylinder (at y = -1/2) in the world."""
    return (pose.group @ pose.shaft @ np.array([0.0, -0.5, 0.0, 1.0]))[:3]


def test_arrow_tip_is_at_origin_plus_force_over_scale() -> None:
    """For random, -y, tiny and zero forces the arrow spans origin -> origin + f/k, radii fixed."""
    rng = np.random.default_rng(3)
    shape = ArrowShape()
    forces = [
        *rng.normal(scale=20.0, size=(20, 3)),
        [0.0, -7.0, 0.0],
        [0.0, 0.0, 1e-3],
        np.zeros(3),
    ]
    for f in forces:
        origin = rng.normal(size=3)
        k = 80.0
        pose = arrow_pose(origin, f, k, shape)
        assert pose.length == pytest.approx(np.linalg.norm(f) / k)
        np.testing.assert_allclose(_tip(pose, shape), origin + np.asarray(f) / k, atol=1e-7)
        np.testing.assert_allclose(_base(pose), origin, atol=1e-6)  # zero shafts: 1e-6 m
        R = pose.group[:3, :3]
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        # The shaft keeps its radius: its x and z axes are not scaled.
        np.testing.assert_allclose(np.linalg.norm(pose.shaft[:3, [0, 2]], axis=0), 1.0)


def test_arrow_length_is_proportional_and_short_heads_shrink() -> None:
    """Doubling the force doubles the length; an arrow shorter than its head shrinks the head."""
    shape = ArrowShape(head_length=0.05)
    a = arrow_pose(np.zeros(3), [0.0, 0.0, 10.0], 100.0, shape)
    b = arrow_pose(np.zeros(3), [0.0, 0.0, 20.0], 100.0, shape)
    assert b.length == pytest.approx(2 * a.length) and a.length == pytest.approx(0.1)
    short = arrow_pose(np.zeros(3), [0.0, 0.0, 2.0], 100.0, shape)  # 0.02 m < head
    assert short.head[0, 0] == pytest.approx(0.4)
    with pytest.raises(ValueError, match="newtons_per_metre"):
        arrow_pose(np.zeros(3), np.ones(3), 0.0, shape)
    with pytest.raises(ValueError, match="head_length"):
        ArrowShape(head_length=-1.0)


def test_rotation_onto_is_a_rotation_taking_source_to_direction() -> None:
    """rotation_onto(s, d) is orthonormal with det 1 and maps s onto d/|d|, also for d = -s."""
    rng = np.random.default_rng(0)
    pairs = [(rng.normal(size=3), rng.normal(size=3)) for _ in range(20)]
    pairs += [(np.array([0.0, 1.0, 0.0]), np.array([0.0, -2.0, 0.0]))]
    pairs += [(np.array([1.0, 0.0, 0.0]), np.array([-1.0, 0.0, 0.0]))]
    for s, d in pairs:
        R = rotation_onto(s, d)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        np.testing.assert_allclose(R @ (s / np.linalg.norm(s)), d / np.linalg.norm(d), atol=1e-12)


def test_nice_force_scale_is_the_smallest_125_value_that_fits() -> None:
    """The scale is the smallest 1-2-5 value [N/m] drawing max_force at most 0.3 m long."""
    assert nice_force_scale(11.57) == 50.0
    assert nice_force_scale(30.0) == 100.0
    assert nice_force_scale(30.01) == 200.0
    assert nice_force_scale(0.002) == pytest.approx(0.01)
    assert nice_force_scale(0.0) == 100.0
    nice = sorted(m * 10.0**e for m in (1, 2, 5) for e in range(-4, 7))  # brute force
    for f in np.geomspace(1e-2, 1e4, 37):
        assert nice_force_scale(float(f)) == pytest.approx(min(v for v in nice if f / v <= 0.3))


# --- meshes ---------------------------------------------------------------------------------

_CUBE_CORNERS = np.array(
    [[x, y, z] for x in (0.0, 1.0) for y in (0.0, 1.0) for z in (0.0, 1.0)], dtype=np.float32
)
# 12 triangles of the unit cube, as indices into _CUBE_CORNERS
_CUBE_FACES = [
    (0, 2, 3), (0, 3, 1), (4, 5, 7), (4, 7, 6), (0, 1, 5), (0, 5, 4),
    (2, 6, 7), (2, 7, 3), (0, 4, 6), (0, 6, 2), (1, 3, 7), (1, 7, 5),
]  # fmt: skip


def _write_binary_stl(path: Path, triangles: np.ndarray) -> None:
    with path.open("wb") as f:
        f.write(b"\0" * 80 + struct.pack("<I", len(triangles)))
        for tri in triangles:
            f.write(struct.pack("<3f", 0.0, 0.0, 0.0))
            for v in tri:
                f.write(struct.pack("<3f", *v))
            f.write(b"\0\0")


def test_stl_binary_and_ascii_give_the_same_indexed_mesh(tmp_path: Path) -> None:
    """A cube STL (binary or ASCII) becomes 8 shared vertices and 12 uint16 faces, same corners."""
    tris = _CUBE_CORNERS[np.array(_CUBE_FACES)]
    _write_binary_stl(tmp_path / "cube.stl", tris)
    ascii_lines = ["solid cube"]
    for tri in tris:
        ascii_lines += ["facet normal 0 0 0", "outer loop"]
        ascii_lines += [f"vertex {v[0]} {v[1]} {v[2]}" for v in tri]
        ascii_lines += ["endloop", "endfacet"]
    (tmp_path / "cube_ascii.stl").write_text("\n".join([*ascii_lines, "endsolid cube"]))
    for name in ("cube.stl", "cube_ascii.stl"):
        mesh = load_stl(tmp_path / name, (2.0, 1.0, 1.0))
        assert mesh.vertices.shape == (8, 3) and mesh.faces.shape == (12, 3)
        assert mesh.faces.dtype == np.uint16
        np.testing.assert_array_equal(mesh.vertices[mesh.faces], tris * [2.0, 1.0, 1.0])
    (tmp_path / "bad.stl").write_bytes(b"not a mesh at all")
    with pytest.raises(RobotDataError, match="neither a binary nor an ASCII STL"):
        load_stl(tmp_path / "bad.stl")


def test_panda_mesh_triangles_equal_the_stl_file() -> None:
    """Every triangle of a Panda collision STL, read with struct, is in the indexed mesh."""
    robot = Robot("panda")
    shapes = geometry_shapes(*collision_geometry(robot.definition))
    link3 = next(s for s in shapes if s.link == "panda_link3")
    data = link3.mesh_file.read_bytes()  # type: ignore[union-attr]
    (count,) = struct.unpack_from("<I", data, 80)
    tris = np.array(
        [struct.unpack_from("<9f", data, 84 + 50 * i + 12) for i in range(count)], dtype=np.float32
    ).reshape(-1, 3, 3)
    mesh = link3.mesh()
    got = {tuple(np.round(t.ravel(), 6)) for t in mesh.vertices[mesh.faces]}
    want = {tuple(np.round(t.ravel(), 6)) for t in tris if len({tuple(v) for v in t}) == 3}
    assert got == want
    assert mesh.nbytes < len(data) / 3  # indexed: shared vertices


def test_collision_geometry_is_read_from_pinocchio_with_link_origins(tmp_path: Path) -> None:
    """Meshes (relative paths, scale), boxes, cylinders and spheres come from Pinocchio's
    GeometryModel with their origins in the link frame, also behind a joint with an offset."""
    _write_binary_stl(tmp_path / "cube.stl", _CUBE_CORNERS[np.array(_CUBE_FACES)])
    inertial = (
        '<inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" '
        'iyz="0"/></inertial>'
    )
    (tmp_path / "r.urdf").write_text(
        f"""<robot name="r">
        <link name="a">{inertial}<collision><origin xyz="1 2 3" rpy="0 0 1.5707963267948966"/>
          <geometry><mesh filename="cube.stl" scale="0.5 0.5 0.5"/></geometry></collision>
          <collision><geometry><box size="0.1 0.2 0.3"/></geometry></collision></link>
        <link name="b">{inertial}<collision><origin xyz="0.1 0 0"/><geometry>
          <cylinder radius="0.05" length="0.4"/></geometry></collision>
          <collision><geometry><sphere radius="0.07"/></geometry></collision></link>
        <joint name="j" type="revolute"><parent link="a"/><child link="b"/>
          <origin xyz="0 0 0.5" rpy="0.3 0 0"/><axis xyz="0 0 1"/>
          <limit lower="-1" upper="1" effort="10" velocity="1"/></joint></robot>"""
    )
    (tmp_path / "r.toml").write_text('urdf = "r.urdf"\nend_effector = "b"\nhome = [0.0]\n')
    shapes = geometry_shapes(*collision_geometry(parse_definition(tmp_path / "r.toml")))
    assert [(s.link, s.kind) for s in shapes] == [
        ("a", ShapeKind.MESH),
        ("a", ShapeKind.BOX),
        ("b", ShapeKind.CYLINDER),
        ("b", ShapeKind.SPHERE),
    ]
    np.testing.assert_allclose(shapes[0].origin[:3, 3], [1, 2, 3])
    np.testing.assert_allclose(shapes[0].origin[:3, 0], [0, 1, 0], atol=1e-12)
    assert shapes[0].size == (0.5, 0.5, 0.5) and shapes[0].mesh_file == tmp_path / "cube.stl"
    np.testing.assert_allclose(shapes[1].size, (0.1, 0.2, 0.3))
    np.testing.assert_allclose(shapes[2].size, (0.05, 0.4))
    assert shapes[3].size == (0.07,)
    np.testing.assert_allclose(shapes[2].origin, se3([0.1, 0, 0], [0, 0, 0]).homogeneous)


# --- arm placements against MuJoCo ----------------------------------------------------------


@pytest.mark.parametrize("model_name", ["panda", "ur5", "xarm7"])
def test_link_and_ring_placements_match_mujoco(model_name: str) -> None:
    """Link placements and ring axes equal MuJoCo's kinematics of the same URDF (moved base)."""
    base = se3([0.3, -0.45, 0.1], [0.1, -0.2, 0.7])
    robot = Robot(model_name, base)
    visual = ArmVisual(robot)
    parent = mujoco.MjSpec()
    wxyz = pin.Quaternion(base.rotation)
    frame = parent.worldbody.add_frame(pos=base.translation, quat=[wxyz.w, wxyz.x, wxyz.y, wxyz.z])
    parent.attach(arm_spec(robot), frame=frame, prefix="a/")
    model = parent.compile()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(7)
    lo, hi = robot.limits.position_lower, robot.limits.position_upper
    for _ in range(3):
        q = rng.uniform(np.maximum(lo, -2.5), np.minimum(hi, 2.5))
        for j, name in enumerate(robot.joint_names):
            data.qpos[model.joint("a/" + name).qposadr[0]] = q[j]
        mujoco.mj_kinematics(model, data)
        placements = visual.link_placements(q)
        checked = 0
        for link, placement in zip(visual.links, placements, strict=True):
            bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "a/" + link.name)
            if bid < 0:
                continue  # a fixed link MuJoCo merged or dropped
            mj = np.eye(4)
            mj[:3, :3] = data.xmat[bid].reshape(3, 3)
            mj[:3, 3] = data.xpos[bid]
            np.testing.assert_allclose(placement, mj, atol=1e-9)
            checked += 1
            for marker in link.joints:
                ring = placement @ marker.placement
                jid = model.joint("a/" + marker.name).id
                axis, anchor = data.xaxis[jid], data.xanchor[jid]
                assert abs(ring[:3, 2] @ axis) == pytest.approx(1.0)
                np.testing.assert_allclose(ring[:3, 3], anchor, atol=1e-9)
        assert checked >= robot.nv
    assert sum(len(link.joints) for link in visual.links) == robot.nv


# --- scene ----------------------------------------------------------------------------------


def test_scene_frame_places_arrows_at_the_grasps_and_colours_the_rings(log: RunLog) -> None:
    """Arrows start at object_pose * grasp and end at + f / k; rings take the ratio's colour."""
    from coop_qp.visualization.animation import scene_for_log

    k = 40.0
    scene = scene_for_log(log, SceneStyle(newtons_per_metre=k))
    tick = 123
    ratio = (np.linspace(0, 1, 7), np.full(7, 0.25))
    state = ViewState(
        q=tuple(q[tick] for q in log.q),
        object_pose=log.object_pose[tick],
        forces=log.grasp_wrenches[tick, :, :3],
        internal_forces=log.internal_wrenches[tick, :, :3],
        torque_ratio=ratio,
    )
    frame = scene.frame(state)
    shape = scene.style.arrow
    for a, arm in enumerate(log.arms):
        grasp_point = (log.object_pose[tick] @ arm.grasp)[:3, 3]
        for internal, f in ((False, state.forces[a]), (True, state.internal_forces[a])):
            path = scene.arrow_path(a, internal)
            group, head = frame.transforms[path], frame.transforms[f"{path}/head"]
            np.testing.assert_allclose(group[:3, 3], grasp_point, atol=1e-12)
            apex = group @ head @ np.array([0.0, 0.5 * shape.head_length, 0.0, 1.0])
            np.testing.assert_allclose(apex[:3], grasp_point + f / k, atol=1e-9)
        for j in range(7):
            np.testing.assert_allclose(
                frame.colours[scene.ring_path(a, j)], torque_ratio_colours(ratio[a][j])
            )
    np.testing.assert_allclose(frame.transforms[scene.object_path], log.object_pose[tick])
    with pytest.raises(ValueError, match=r"forces must be \(2, 3\)"):
        scene.frame(
            ViewState(state.q, state.object_pose, np.zeros((3, 3)), np.zeros((2, 3)), ratio)
        )
    with pytest.raises(ValueError, match="one grasp per arm"):
        TeamScene([Robot("panda")], [0.1, 0.1, 0.1], [])


def test_frame_commands_send_only_what_changed(log: RunLog) -> None:
    """With the previous frame given, unchanged placements and colours are not re-sent."""
    from coop_qp.visualization.animation import scene_for_log

    scene = scene_for_log(log)
    frames = log_frames(log, 30.0)
    f0 = scene.frame(frames.states[0])
    all_cmds = scene.frame_commands(f0)
    assert scene.frame_commands(f0, previous=f0) == []
    f1 = scene.frame(frames.states[5])
    changed = scene.frame_commands(f1, previous=f0)
    assert 0 < len(changed) < len(all_cmds)
    base_link = scene.link_paths(0)[0]
    assert not any(c.get("path") == base_link for c in changed)  # the base never moves


# --- animation ------------------------------------------------------------------------------


def test_frame_count_and_ticks_decimate_to_the_frame_rate() -> None:
    """n = 1 + floor(duration * fps); frame k shows the tick nearest to t0 + k / fps."""
    assert frame_count(2.0, 30.0) == 61
    assert frame_count(2.999, 30.0) == 90
    assert frame_count(0.0, 30.0) == 1
    t = np.arange(2001) * 1e-3
    ticks = frame_ticks(t, 30.0)
    assert ticks.size == 61
    np.testing.assert_array_equal(ticks, np.round(np.arange(61) / 30.0 * 1000).astype(int))
    assert frame_ticks(np.array([0.0]), 30.0).tolist() == [0]
    with pytest.raises(ValueError, match="fps must be a positive"):
        frame_count(1.0, 0.0)
    with pytest.raises(ValueError, match="increasing"):
        frame_ticks(np.array([0.0, 0.0]), 30.0)


def test_frames_keep_torque_peaks_between_frames(log: RunLog) -> None:
    """A torque spike between two frames shows in the later frame's ring colour, not lost."""
    spiked = RunLog(**{**log.__dict__, "tau": [tau.copy() for tau in log.tau]})
    frames = log_frames(spiked, 30.0)
    k = 4
    spike_tick = int(frames.ticks[k - 1] + frames.ticks[k]) // 2
    spiked.tau[1][spike_tick, 2] = 2.0 * spiked.arms[1].torque_limit[2]
    frames = log_frames(spiked, 30.0)
    assert spike_tick not in frames.ticks.tolist()
    assert frames.states[k].torque_ratio[1][2] == pytest.approx(2.0)
    assert frames.states[k + 1].torque_ratio[1][2] < 1.0


def test_animation_tracks_have_one_key_per_frame_and_skip_still_nodes(log: RunLog) -> None:
    """Every track has n_frames keys; fixed nodes (the arms' bases) get none."""
    from coop_qp.visualization.animation import scene_for_log

    scene = scene_for_log(log)
    frames = log_frames(log, 30.0)
    cmd = animation_command(scene, [scene.frame(s) for s in frames.states], 30.0)
    n = frame_count(float(log.t[-1] - log.t[0]), 30.0)
    paths = {a["path"] for a in cmd["animations"]}
    assert scene.object_path in paths
    assert scene.link_paths(0)[0] not in paths and scene.link_paths(1)[0] not in paths
    for anim in cmd["animations"]:
        assert anim["clip"]["fps"] == 30.0
        for track in anim["clip"]["tracks"]:
            assert track["times"].size == n
            width = {"vector3": 3, "quaternion": 4, "color": 3}[track["type"]]
            assert track["values"].size == n * width


# --- replay page ----------------------------------------------------------------------------


def test_replay_page_is_self_contained_and_deduplicates_meshes(log: RunLog) -> None:
    """The page loads nothing from outside, stores each mesh once, and is byte-reproducible."""
    page = render_html(log, fps=30.0)
    assert render_html(log, fps=30.0) == page
    assert not re.search(r"<script[^>]*\bsrc=|<link\b|<img\b|<iframe\b", page)
    assert "fetch(" not in page.split("coop-qp-blobs")[1]
    blobs, cmds = _page_data(page)
    assert len(blobs) == len(set(blobs))
    mesh_objects = [
        c["object"]["geometries"][0]["data"]["index"]["array"]["$blob"]
        for c in cmds
        if c["type"] == "set_object"
        and c["object"]["geometries"][0]["type"] == "BufferGeometry"
        and "index" in c["object"]["geometries"][0]["data"]
    ]
    # Two Pandas: 10 STL meshes each (link0..7, hand) -> 9 distinct index buffers, shared.
    assert len(mesh_objects) == 2 * len(set(mesh_objects))
    anim = next(c for c in cmds if c["type"] == "set_animation")
    n = frame_count(float(log.t[-1] - log.t[0]), 30.0)
    assert f'data-expected-frames="{n}"' in page
    times = {a["clip"]["tracks"][0]["times"]["$blob"] for a in anim["animations"]}
    assert len(times) == 1 and len(blobs[times.pop()]) == 4 * n
    assert len(page) < 1_200_000


def test_replay_from_a_saved_run_is_the_same_page(log: RunLog, tmp_path: Path) -> None:
    """coop-qp replay RUN --html: a saved and reloaded log gives the same page."""
    from coop_qp.visualization import write_html

    path = log.save(tmp_path / "run.npz")
    out = write_html(RunLog.load(path), tmp_path / "replay" / "out.html")
    assert out.read_text(encoding="utf-8") == render_html(log)


# --- live viewer ----------------------------------------------------------------------------


class _FakeWindow:
    def __init__(self) -> None:
        self.sent: list[dict] = []

    def send(self, command) -> None:  # type: ignore[no-untyped-def]
        import umsgpack

        data = command.lower()
        umsgpack.packb(data)  # what meshcat's ViewerWindow.send does with it
        self.sent.append(data)


class _FakeVisualizer:
    def __init__(self) -> None:
        self.window = _FakeWindow()

    def url(self) -> str:
        return "http://127.0.0.1:7000/static/"


class _FakeClock:
    """Wall time advancing by `per_call` every reading, and by what is slept."""

    def __init__(self, per_call: float) -> None:
        self.now = 0.0
        self.per_call = per_call
        self.slept = 0.0

    def __call__(self) -> float:
        self.now += self.per_call
        return self.now

    def sleep(self, seconds: float) -> None:
        self.slept += seconds
        self.now += seconds


def _feed(viewer: LiveViewer, log: RunLog) -> None:
    feed_log(viewer, log)


def test_live_viewer_is_rate_limited_and_paced_to_real_time(log: RunLog) -> None:
    """A fast simulation is slowed to real time, with at most max_rate updates per second."""
    clock = _FakeClock(per_call=1e-5)  # a tick costs 10 us of wall time: 100x real time
    viewer = LiveViewer(_FakeVisualizer(), max_rate=20.0, clock=clock, sleep=clock.sleep)
    _feed(viewer, log)
    duration = float(log.t[-1] - log.t[0])
    assert clock.now == pytest.approx(duration, abs=0.01)  # paced: wall time = simulated time
    assert 0.8 * 20 * duration <= viewer.updates <= 20 * duration + 2
    sent = viewer.visualizer.window.sent
    assert sent[0] == {"type": "delete", "path": "/meshcat/coop_qp"}
    assert any(c["type"] == "set_object" for c in sent)
    assert viewer.status == "ok"


def test_live_viewer_without_pacing_never_sleeps(log: RunLog) -> None:
    """realtime_factor=None runs as fast as it can; updates stay rate limited; last tick shown."""
    clock = _FakeClock(per_call=1e-5)
    viewer = LiveViewer(_FakeVisualizer(), realtime_factor=None, clock=clock, sleep=clock.sleep)
    _feed(viewer, log)
    assert clock.slept == 0.0
    wall = clock.now
    assert viewer.updates <= math.ceil(30 * wall) + 2
    last = viewer.visualizer.window.sent[-1]
    assert last["type"] in {"set_transform", "set_property"}
    with pytest.raises(ValueError, match="realtime_factor"):
        LiveViewer(_FakeVisualizer(), realtime_factor=0.0)


def test_live_viewer_is_a_run_observer_and_plays_a_log(log: RunLog) -> None:
    """LiveViewer satisfies RunObserver; play(log) sends the scene and a looping animation."""
    from coop_qp.visualization import RunObserver

    viewer = LiveViewer(_FakeVisualizer())
    assert isinstance(viewer, RunObserver)
    viewer.play(log, fps=10.0)
    sent = viewer.visualizer.window.sent
    anim = sent[-1]
    assert anim["type"] == "set_animation"
    n = frame_count(float(log.t[-1] - log.t[0]), 10.0)
    for a in anim["animations"]:
        for track in a["clip"]["tracks"]:
            assert len(track["times"].data) == 4 * n  # a Float32Array extension, n keys


def test_a_one_tick_run_replays_as_one_frame(log: RunLog) -> None:
    """A run that stopped after its first tick still gives a page, with one frame."""
    one = RunLog(
        **{
            **log.__dict__,
            "t": log.t[:1],
            "q": [q[:1] for q in log.q],
            "qd": [q[:1] for q in log.qd],
            "tau": [t[:1] for t in log.tau],
            "object_pose": log.object_pose[:1],
            "desired_pose": log.desired_pose[:1],
            "grasp_wrenches": log.grasp_wrenches[:1],
            "internal_wrenches": log.internal_wrenches[:1],
            "tick_time": log.tick_time[:1],
            "status": "controller failed at t = 0.0000 s: test",
        }
    )
    page = render_html(one)
    assert 'data-expected-frames="1"' in page
    blobs, cmds = _page_data(page)
    anim = next(c for c in cmds if c["type"] == "set_animation")
    for a in anim["animations"]:
        for track in a["clip"]["tracks"]:
            assert len(blobs[track["times"]["$blob"]]) == 4
    assert "controller failed at t = 0.0000 s: test" in page
