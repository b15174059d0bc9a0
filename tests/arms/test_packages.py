"""A robot of the user's own: a ROS-style package built here from the installed UR5 files.

The package ``my_arm_description`` holds the UR5's meshes under ``package://`` URIs, the
original ``.dae`` visuals, one ``.dae`` collision mesh and a continuous wrist joint. Its
dynamics must equal the installed UR5's, in Pinocchio and in MuJoCo.
"""

from __future__ import annotations

import hashlib
import re
import shutil
from collections.abc import Iterator
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest
import trimesh

from coop_qp.arms.catalog import parse_definition
from coop_qp.arms.packages import collision_geometry, prepare_urdf, stl_mesh
from coop_qp.arms.robot import Robot
from coop_qp.arms.robot_data import resolve_urdf, robots_directory
from coop_qp.cli import main
from coop_qp.exceptions import MeshNotFoundError, RobotDefinitionError
from coop_qp.simulation.model_check import check_robot
from coop_qp.simulation.mujoco_scene import arm_spec
from coop_qp.spatial import se3
from coop_qp.visualization.arm_visual import ArmVisual
from coop_qp.visualization.meshes import load_stl

_ERD_MESHES = "package://example-robot-data/robots/ur_description/meshes/ur5/"
_HOME = "[0.0, -1.571, 1.571, -1.571, -1.571, 0.0]"


@pytest.fixture(scope="module", autouse=True)
def mesh_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """Converted meshes go to a fresh cache folder, not the user's."""
    cache = tmp_path_factory.mktemp("cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("COOP_QP_CACHE_DIR", str(cache))
        yield cache


def _build_package(root: Path, *, mimic: bool = False) -> Path:
    """``root/pkgs/my_arm_description`` from the installed UR5, and ``root/robots/my_arm.toml``."""
    package = root / "pkgs" / "my_arm_description"
    source = robots_directory() / "ur_description" / "meshes" / "ur5"
    shutil.copytree(source, package / "meshes")
    wrist3 = trimesh.load(package / "meshes" / "collision" / "wrist3.stl", force="mesh")
    (package / "meshes" / "collision" / "wrist3.dae").write_bytes(
        trimesh.exchange.dae.export_collada(wrist3)
    )
    (package / "meshes" / "collision" / "wrist3.stl").unlink()
    text = resolve_urdf("ur_description/urdf/ur5_robot.urdf").read_text()
    text = text.replace(_ERD_MESHES, "package://my_arm_description/meshes/")
    text = text.replace("collision/wrist3.stl", "collision/wrist3.dae")
    head, tail = text.split('<joint name="wrist_3_joint" type="revolute">')
    tail = tail.replace(' lower="-6.28318530718" upper="6.28318530718"', "", 1)
    text = head + '<joint name="wrist_3_joint" type="continuous">' + tail
    if mimic:
        text = text.replace(
            '<axis xyz="0 1 0"/>\n    <limit effort="28.0" velocity="3.2"/>',
            '<axis xyz="0 1 0"/>\n    <limit effort="28.0" velocity="3.2"/>\n'
            '    <mimic joint="wrist_2_joint"/>',
        )
        assert "<mimic" in text
    (package / "urdf").mkdir()
    (package / "urdf" / "my_arm.urdf").write_text(text)
    (root / "robots").mkdir()
    robot_file = root / "robots" / "my_arm.toml"
    robot_file.write_text(
        'name = "my_arm"\ndescription = "a UR5 in a package of its own"\n'
        'urdf = "../pkgs/my_arm_description/urdf/my_arm.urdf"\npackage_dirs = ["../pkgs"]\n'
        f'end_effector = "tool0"\nhome = {_HOME}\n'
    )
    return robot_file


@pytest.fixture(scope="module")
def my_arm(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _build_package(tmp_path_factory.mktemp("lab"))


def test_package_arm_has_the_ur5_dynamics(my_arm: Path, rng: np.random.Generator) -> None:
    """The package arm (continuous wrist: one coordinate) has the installed UR5's M, nle and pose."""
    mine, ur5 = Robot(parse_definition(my_arm)), Robot("ur5")
    assert mine.nq == mine.nv == 6
    assert mine.limits.position_lower[5] == -np.inf and mine.limits.position_upper[5] == np.inf
    for _ in range(5):
        q, qd = rng.uniform(-np.pi, np.pi, 6), rng.normal(0.0, 1.0, 6)
        a, b = mine.terms(q, qd), ur5.terms(q, qd)
        np.testing.assert_allclose(a.A, b.A, atol=1e-12)
        np.testing.assert_allclose(a.b + a.g, b.b + b.g, atol=1e-12)
        np.testing.assert_allclose(a.pose.homogeneous, b.pose.homogeneous, atol=1e-12)


def test_check_passes_for_the_package_arm(my_arm: Path) -> None:
    """Pinocchio and MuJoCo agree on the package arm to 1e-9; the continuous joint is named."""
    check = check_robot(my_arm, states=10)
    assert check.ok, check.report()
    assert check.continuous_joints == ("wrist_3_joint",)
    assert check.package_dirs[0] == my_arm.parent.parent.resolve() / "pkgs"
    assert 0.9 < check.workspace.reach < 1.1  # the UR5 reaches about 0.85 m from the shoulder
    report = check.report()
    assert "continuous: wrist_3_joint" in report and "result: ok" in report
    spec = arm_spec(check.robot)
    model = spec.compile()
    hinge = model.joint("wrist_3_joint")
    assert model.jnt_type[hinge.id] == mujoco.mjtJoint.mjJNT_HINGE
    assert not model.jnt_limited[hinge.id]


def test_dae_collision_mesh_is_converted_once_by_content(my_arm: Path, mesh_cache: Path) -> None:
    """The .dae collision mesh becomes a cached STL named by its SHA-256, with the STL's triangles."""
    dae = (
        my_arm.parent.parent / "pkgs" / "my_arm_description" / "meshes" / "collision" / "wrist3.dae"
    )
    converted = stl_mesh(dae)
    assert converted.parent == mesh_cache / "meshes"
    assert converted.stem == hashlib.sha256(b"coop_qp-stl-1" + dae.read_bytes()).hexdigest()
    stamp = converted.stat().st_mtime_ns
    assert stl_mesh(dae) == converted and converted.stat().st_mtime_ns == stamp
    original = load_stl(robots_directory() / "ur_description/meshes/ur5/collision/wrist3.stl")
    mesh = load_stl(converted)
    key = lambda m: {tuple(np.round(t.ravel(), 5)) for t in m.vertices[m.faces]}  # noqa: E731
    assert key(mesh) == key(original)


def test_viewer_mujoco_and_pinocchio_read_the_same_meshes(my_arm: Path) -> None:
    """The viewer's shapes are Pinocchio's geometry objects; MuJoCo's mesh geoms use the same files
    and its bodies sit where the viewer puts the links (moved base, random q)."""
    base = se3([0.2, -0.3, 0.1], [0.1, 0.2, -0.4])
    robot = Robot(parse_definition(my_arm), base)
    visual = ArmVisual(robot)
    model, geometry = collision_geometry(robot.definition)
    files = sorted(o.meshPath for o in geometry.geometryObjects if o.meshPath.endswith(".stl"))
    drawn = sorted(str(s.mesh_file) for link in visual.links for s in link.shapes if s.mesh_file)
    assert drawn == files and len(files) == 7
    assert any("/cache" in f for f in files)  # wrist3.dae, converted
    mujoco_files = {
        mesh.file
        for mesh in mujoco.MjSpec.from_string(prepare_urdf(robot.definition).mujoco_xml).meshes
    }
    assert mujoco_files == set(files)
    parent = mujoco.MjSpec()
    wxyz = pin.Quaternion(base.rotation)
    frame = parent.worldbody.add_frame(pos=base.translation, quat=[wxyz.w, wxyz.x, wxyz.y, wxyz.z])
    parent.attach(arm_spec(robot), frame=frame, prefix="a/")
    m = parent.compile()
    d = mujoco.MjData(m)
    q = np.random.default_rng(3).uniform(-np.pi, np.pi, 6)
    for name, value in zip(robot.joint_names, q, strict=True):
        d.qpos[m.jnt_qposadr[m.joint("a/" + name).id]] = value
    mujoco.mj_kinematics(m, d)
    for link, placement in zip(visual.links, visual.link_placements(q), strict=True):
        body = m.body("a/" + link.name).id
        np.testing.assert_allclose(placement[:3, 3], d.xpos[body], atol=1e-9)
        np.testing.assert_allclose(placement[:3, :3], d.xmat[body].reshape(3, 3), atol=1e-9)


def test_ros_package_path_is_honoured(my_arm: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Without package_dirs, the package is found through ROS_PACKAGE_PATH (the package itself)."""
    bare = my_arm.with_name("bare.toml")
    bare.write_text(my_arm.read_text().replace('package_dirs = ["../pkgs"]\n', ""))
    with pytest.raises(MeshNotFoundError):
        prepare_urdf(parse_definition(bare))
    monkeypatch.setenv(
        "ROS_PACKAGE_PATH", str(my_arm.parent.parent / "pkgs" / "my_arm_description")
    )
    assert Robot(parse_definition(bare)).nv == 6


def test_unresolved_mesh_names_urdf_link_path_and_folders(my_arm: Path, tmp_path: Path) -> None:
    """A mesh that does not resolve is an error naming the URDF, link, URI and folders searched."""
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(
        (my_arm.parent.parent / "pkgs/my_arm_description/urdf/my_arm.urdf")
        .read_text()
        .replace("package://my_arm_description/meshes/", "package://my_arm_description/")
    )
    robot_file = tmp_path / "arm.toml"
    robot_file.write_text(
        f'urdf = "arm.urdf"\npackage_dirs = ["{my_arm.parent.parent / "pkgs"}"]\n'
        f'end_effector = "tool0"\nhome = {_HOME}\n'
    )
    with pytest.raises(MeshNotFoundError) as info:
        Robot(parse_definition(robot_file))
    error = info.value
    assert (error.urdf, error.link) == (urdf.resolve(), "base_link")
    assert error.uri == "package://my_arm_description/visual/base.dae"
    assert error.searched[0] == str(my_arm.parent.parent / "pkgs")
    assert str(error).startswith(
        f"{urdf.resolve()}: link 'base_link' names mesh "
        f"'package://my_arm_description/visual/base.dae', which is not a file. Package folders "
        f"searched: {my_arm.parent.parent / 'pkgs'}, "
    )
    assert str(error).endswith(
        "Add the folder that holds the package to 'package_dirs' in the robot file or to "
        "ROS_PACKAGE_PATH, or its install prefix to AMENT_PREFIX_PATH."
    )


def test_bad_robot_files_are_named(tmp_path: Path) -> None:
    """A missing URDF or package folder is a definition error naming the file and the field."""
    bad = tmp_path / "bad.toml"
    bad.write_text(f'urdf = "nowhere.urdf"\nend_effector = "tool0"\nhome = {_HOME}\n')
    with pytest.raises(RobotDefinitionError, match=r"'urdf' = 'nowhere.urdf' is not a file"):
        Robot(parse_definition(bad))
    bad.write_text(
        f'urdf = "x.urdf"\npackage_dirs = ["missing"]\nend_effector = "tool0"\nhome = {_HOME}\n'
    )
    with pytest.raises(
        RobotDefinitionError, match=r"field 'package_dirs': entry 'missing' is not a folder"
    ):
        parse_definition(bad)


def test_mimic_joints_must_be_locked(tmp_path: Path) -> None:
    """An unlocked mimic joint is rejected with the fix; locked, the arm loads with 5 joints."""
    robot_file = _build_package(tmp_path, mimic=True)
    with pytest.raises(
        RobotDefinitionError,
        match=r"joint 'wrist_3_joint' of my_arm.urdf mimics 'wrist_2_joint'.*locked_joints = \{ wrist_3_joint = 0.0 \}",
    ):
        Robot(parse_definition(robot_file))
    robot_file.write_text(
        robot_file.read_text().replace(
            f"home = {_HOME}",
            "locked_joints = { wrist_3_joint = 0.0 }\nhome = [0.0, -1.571, 1.571, -1.571, -1.571]",
        )
    )
    check = check_robot(robot_file, states=5)
    assert check.ok and check.robot.nv == 5


def test_check_command_exit_codes(
    my_arm: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`robots --check` exits 0 for a good file and 2 with a message for a massless moving link."""
    assert main(["robots", "--check", str(my_arm), "--states", "5"]) == 0
    assert "result: ok" in capsys.readouterr().out
    urdf = my_arm.parent.parent / "pkgs/my_arm_description/urdf/my_arm.urdf"
    text = urdf.read_text()
    start = text.index('<link name="forearm_link">')
    inertial = (
        text.index("<inertial>", start),
        text.index("</inertial>", start) + len("</inertial>"),
    )
    (tmp_path / "arm.urdf").write_text(text[: inertial[0]] + text[inertial[1] :])
    (tmp_path / "arm.toml").write_text(
        my_arm.read_text()
        .replace("../pkgs/my_arm_description/urdf/my_arm.urdf", "arm.urdf")
        .replace('"../pkgs"', f'"{my_arm.parent.parent / "pkgs"}"')
    )
    assert main(["robots", "--check", str(tmp_path / "arm.toml")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(
        f"coop-qp: error: MuJoCo cannot load {tmp_path / 'arm.urdf'} (robot 'my_arm'): "
    )
    assert "Every moving link needs a positive mass" in err


def test_check_reports_a_perturbed_model() -> None:
    """A 1 % heavier link in MuJoCo is a mismatch of M, bias and gravity, found at its joint."""
    from coop_qp.models.rigid_object import RigidObject
    from coop_qp.simulation.model_check import compare_with_mujoco
    from coop_qp.simulation.mujoco_scene import Scene

    robot = Robot("ur5")
    scene = Scene(
        [robot],
        RigidObject.box(0.5, [0.05] * 3),
        robot.frame_pose(robot.home),
        [pin.SE3.Identity()],
    )
    scene.model.body_mass[scene.model.body("arm0/forearm_link").id] *= 1.01
    rng = np.random.default_rng(1)
    states = [(rng.uniform(-np.pi, np.pi, 6), rng.normal(0, 1, 6)) for _ in range(3)]
    result = {c.quantity: c for c in compare_with_mujoco(robot, scene, states)}
    assert not result["mass matrix"].ok and not result["gravity torques"].ok
    assert not result["bias torques"].ok
    assert result["hand placement"].ok and result["hand Jacobian"].ok
    assert result["gravity torques"].worst_joint in ("shoulder_lift_joint", "elbow_joint")


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["augmented_object", "qp", "qp_minimax", "adaptive"])
def test_task_with_the_package_arm_runs_and_replays(
    my_arm: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, controller: str
) -> None:
    """Two package arms carry the two-UR5 box under every controller, as the UR5s do; the
    replay page holds one node per drawn link of both arms."""
    from coop_qp.api import run
    from coop_qp.scenario.task_file import find_task
    from coop_qp.visualization import write_html

    monkeypatch.setenv("COOP_QP_ROBOT_PATH", str(my_arm.parent))
    task = tmp_path / "two_my_arm_box.toml"
    task.write_text(
        find_task("two_ur5_box").read_text().replace('model = "ur5"', 'model = "my_arm"')
    )
    result = run(task, controller=controller, duration=1.0)
    assert result.metrics.status == "ok"
    reference = run("two_ur5_box", controller=controller, duration=1.0)
    assert result.metrics.position_error_max_m == pytest.approx(
        reference.metrics.position_error_max_m, rel=1e-6, abs=1e-9
    )
    if controller == "augmented_object":
        page = write_html(result.log, tmp_path / "replay.html").read_text()
        for arm in ("left", "right"):
            assert f"/meshcat/coop_qp/arms/{arm}/wrist_3_link" in page


def test_a_urdf_whose_links_are_no_tree_is_refused_before_pinocchio(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A kinematic cycle (Pinocchio's parser crashed on one), a link with two parent joints
    and a joint to an undefined link are named with the fix; ``coop-qp robots`` lists the
    good robots and names the broken file."""
    inertial = (
        '<inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" '
        'iyz="0"/></inertial>'
    )
    links = "".join(f'<link name="{n}">{inertial}</link>' for n in "abc")

    def joint(name: str, parent: str, child: str) -> str:
        return (
            f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child '
            f'link="{child}"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" '
            f'velocity="1"/></joint>'
        )

    cases = {
        "cycle": (
            [("j1", "a", "b"), ("j2", "b", "c"), ("j3", "c", "a")],
            "the joints of cycle.urdf form a cycle through link",
        ),
        "two_parents": (
            [("j1", "a", "b"), ("j2", "b", "c"), ("j3", "a", "c")],
            "link 'c' of two_parents.urdf is the child of two joints",
        ),
        "dangling": (
            [("j1", "a", "b"), ("j2", "b", "z")],
            "joint 'j2' of dangling.urdf names child link 'z', which the URDF does not define",
        ),
    }
    for name, (joints, message) in cases.items():
        body = links + "".join(joint(*j) for j in joints)
        (tmp_path / f"{name}.urdf").write_text(f'<robot name="{name}">{body}</robot>')
        robot_file = tmp_path / f"{name}.toml"
        robot_file.write_text(f'urdf = "{name}.urdf"\nend_effector = "c"\nhome = [0.0, 0.0, 0.0]\n')
        with pytest.raises(RobotDefinitionError, match=re.escape(message)):
            prepare_urdf(parse_definition(robot_file))
    monkeypatch.setenv("COOP_QP_ROBOT_PATH", str(tmp_path))
    assert main(["robots"]) == 2
    captured = capsys.readouterr()
    assert "panda" in captured.out
    assert "coop-qp: broken robot file cycle:" in captured.err


def test_a_symlink_loop_in_package_dirs_is_named(tmp_path: Path) -> None:
    """package_dirs naming a loop of links is a RobotDefinitionError, not a RuntimeError."""
    (tmp_path / "loop").symlink_to("loop")
    robot_file = tmp_path / "arm.toml"
    robot_file.write_text(
        'urdf = "x.urdf"\nend_effector = "e"\nhome = [0.0]\npackage_dirs = ["loop"]\n'
    )
    with pytest.raises(RobotDefinitionError, match="field 'package_dirs': an entry cannot be"):
        parse_definition(robot_file)


def test_an_unwritable_mesh_cache_is_named(
    my_arm: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """COOP_QP_CACHE_DIR a file, or under /proc: a RobotDataError naming the variable."""
    from coop_qp.exceptions import RobotDataError

    dae = (
        my_arm.parent.parent / "pkgs" / "my_arm_description" / "meshes" / "collision" / "wrist3.dae"
    )
    (tmp_path / "a_file").write_text("")
    for cache in (tmp_path / "a_file", Path("/proc/coop_qp_cache")):
        monkeypatch.setenv("COOP_QP_CACHE_DIR", str(cache))
        with pytest.raises(RobotDataError, match="point COOP_QP_CACHE_DIR at a writable folder"):
            stl_mesh(dae)
