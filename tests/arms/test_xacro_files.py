"""A ROS 2 robot: a UR5 description package installed in an ament prefix, named by a xacro
wrapper with arguments, found through AMENT_PREFIX_PATH and expanded without ROS.

The package ``my_ur5_description`` is built here from example-robot-data's UR5 files, laid out
as ``colcon build`` installs it (``PREFIX/share/my_ur5_description/{package.xml,urdf,meshes}``
and the ament resource index). Its dynamics must equal the installed UR5's, and the xacro
argument (a tool length) must move the end effector by exactly that length.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from coop_qp.arms.catalog import parse_definition
from coop_qp.arms.packages import package_search_path, prepare_urdf
from coop_qp.arms.robot import Robot
from coop_qp.arms.robot_data import resolve_urdf, robots_directory
from coop_qp.arms.xacro_files import package_roots
from coop_qp.cli import main
from coop_qp.exceptions import MeshNotFoundError, RobotDefinitionError

pytest.importorskip("xacrodoc")

_PACKAGE = "my_ur5_description"
_ERD_MESHES = "package://example-robot-data/robots/ur_description/meshes/ur5/"
_HOME = "[0.0, -1.571, 1.571, -1.571, -1.571, 0.0]"
_WRAPPER = f"""<?xml version="1.0"?>
<robot name="ur5_with_tool" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:arg name="tool_length" default="0.0"/>
  <xacro:property name="tool_length" value="$(arg tool_length)"/>
  <xacro:include filename="$(find {_PACKAGE})/urdf/ur5_body.xacro"/>
  <link name="tool_tip"/>
  <joint name="tool_tip_joint" type="fixed">
    <parent link="tool0"/>
    <child link="tool_tip"/>
    <origin xyz="0 0 ${{tool_length}}" rpy="0 0 0"/>
  </joint>
</robot>
"""


@pytest.fixture(autouse=True)
def mesh_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Converted meshes go to a fresh cache folder; no ROS path from the environment."""
    monkeypatch.setenv("COOP_QP_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)


def _install_prefix(root: Path) -> Path:
    """An ament install prefix ``root/install`` holding ``my_ur5_description``."""
    prefix = root / "install"
    share = prefix / "share" / _PACKAGE
    shutil.copytree(robots_directory() / "ur_description" / "meshes" / "ur5", share / "meshes")
    body = resolve_urdf("ur_description/urdf/ur5_robot.urdf").read_text()
    body = body.replace(_ERD_MESHES, f"package://{_PACKAGE}/meshes/")
    body = body.split("?>", 1)[1]  # the XML declaration cannot follow the comment
    head, rest = body.split("<robot ", 1)
    body = head + '<robot xmlns:xacro="http://www.ros.org/wiki/xacro">' + rest.split(">", 1)[1]
    (share / "urdf").mkdir()
    (share / "urdf" / "ur5_body.xacro").write_text(body)
    (share / "urdf" / "ur5.urdf.xacro").write_text(_WRAPPER)
    (share / "package.xml").write_text(
        f'<?xml version="1.0"?><package format="3"><name>{_PACKAGE}</name>'
        "<version>0.1.0</version><description>UR5 for a test</description>"
        '<maintainer email="dev@coop-qp.invalid">coop_qp</maintainer>'
        "<license>BSD-3-Clause</license><buildtool_depend>ament_cmake</buildtool_depend>"
        "</package>"
    )
    index = prefix / "share" / "ament_index" / "resource_index" / "packages"
    index.mkdir(parents=True)
    (index / _PACKAGE).write_text("")
    return prefix


def _robot_file(root: Path, tool_length: float = 0.1) -> Path:
    path = root / "robots" / "ros2_ur5.toml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(
        f'name = "ros2_ur5"\nurdf = "package://{_PACKAGE}/urdf/ur5.urdf.xacro"\n'
        f'end_effector = "tool_tip"\nhome = {_HOME}\n'
        f"xacro_args = {{ tool_length = {tool_length} }}\n"
    )
    return path


def test_ament_prefix_share_folders_are_searched(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """AMENT_PREFIX_PATH=A:B puts A/share and B/share on the package search path, after
    ROS_PACKAGE_PATH, and the package is found as share/<name>."""
    prefix = _install_prefix(tmp_path)
    other = tmp_path / "other"
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "ros1"))
    monkeypatch.setenv("AMENT_PREFIX_PATH", f"{other}:{prefix}")
    definition = parse_definition(_robot_file(tmp_path))
    search = package_search_path(definition)
    assert search[:3] == (tmp_path / "ros1", other / "share", prefix / "share")
    assert package_roots(search)[_PACKAGE] == prefix / "share" / _PACKAGE


def test_xacro_robot_from_an_ament_prefix_equals_the_installed_ur5(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The expanded xacro has the tool length given as its argument; its dynamics equal
    the installed UR5's and its end effector is tool0 moved 0.1 m along tool0's z."""
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(_install_prefix(tmp_path)))
    definition = parse_definition(_robot_file(tmp_path, tool_length=0.1))
    assert definition.xacro_args == {"tool_length": "0.1"}
    prepared = prepare_urdf(definition)
    assert '<robot name="ur5_with_tool"' in prepared.pinocchio_xml
    assert f"{tmp_path}/install/share/{_PACKAGE}/meshes/collision/base.stl" in prepared.mujoco_xml
    mine, ur5 = Robot(definition), Robot("ur5")
    q = np.random.default_rng(4).uniform(-np.pi, np.pi, 6)
    np.testing.assert_allclose(
        pin.crba(mine.model, mine.data, q), pin.crba(ur5.model, ur5.data, q), atol=1e-12
    )
    tool0 = ur5.frame_pose(q)
    tip = mine.frame_pose(q)
    np.testing.assert_allclose(tip.rotation, tool0.rotation, atol=1e-12)
    np.testing.assert_allclose(
        tip.translation, tool0.translation + 0.1 * tool0.rotation[:, 2], atol=1e-12
    )


def test_robots_check_passes_on_the_ros2_robot(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """coop-qp robots --check on the xacro robot: Pinocchio and MuJoCo agree (exit 0)."""
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(_install_prefix(tmp_path)))
    assert main(["robots", "--check", str(_robot_file(tmp_path))]) == 0
    out = capsys.readouterr().out
    assert "ur5.urdf.xacro" in out


def test_without_the_prefix_the_package_is_named(tmp_path: Path) -> None:
    """Without AMENT_PREFIX_PATH the URDF does not resolve and the message says where to look;
    a wrapper of one's own whose $(find) package is on no path names the xacro, the package
    and the variables, and package_dirs serve $(find) too; xacro_args on a URDF is refused."""
    prefix = _install_prefix(tmp_path)
    with pytest.raises(RobotDefinitionError, match="is not a file"):
        prepare_urdf(parse_definition(_robot_file(tmp_path)))
    wrapper = tmp_path / "cell" / "my_cell.urdf.xacro"  # outside the package
    wrapper.parent.mkdir()
    wrapper.write_text(_WRAPPER)
    robot = tmp_path / "cell" / "cell.toml"
    robot.write_text(
        f'urdf = "my_cell.urdf.xacro"\nend_effector = "tool_tip"\nhome = {_HOME}\n'
        "xacro_args = { tool_length = 0.1 }\n"
    )
    with pytest.raises(RobotDefinitionError) as info:
        prepare_urdf(parse_definition(robot))
    message = str(info.value)
    assert message.startswith(f"{robot}: cannot expand xacro {wrapper} with arguments")
    assert _PACKAGE in message and "AMENT_PREFIX_PATH" in message
    robot.write_text(
        f'urdf = "my_cell.urdf.xacro"\npackage_dirs = ["{prefix / "share"}"]\n'
        f'end_effector = "tool_tip"\nhome = {_HOME}\n'
        "xacro_args = { tool_length = 0.1 }\n"
    )
    assert Robot(parse_definition(robot)).nv == 6
    plain = tmp_path / "plain.toml"
    plain.write_text(
        f'urdf = "x.urdf"\nend_effector = "tool0"\nhome = {_HOME}\nxacro_args = {{ a = "b" }}\n'
    )
    with pytest.raises(RobotDefinitionError) as info:
        parse_definition(plain)
    assert str(info.value) == (
        f"{plain}: field 'xacro_args': applies to a .xacro file only; 'urdf' = 'x.urdf' is not one."
    )


def test_mesh_message_names_the_ament_prefix(tmp_path: Path) -> None:
    """An unresolved mesh says to add the package's folder to package_dirs, ROS_PACKAGE_PATH
    or AMENT_PREFIX_PATH."""
    prefix = _install_prefix(tmp_path)
    shutil.rmtree(prefix / "share" / _PACKAGE / "meshes")
    robot = tmp_path / "r.toml"
    robot.write_text(
        f'urdf = "{prefix}/share/{_PACKAGE}/urdf/ur5.urdf.xacro"\n'
        f'package_dirs = ["{prefix / "share"}"]\nend_effector = "tool_tip"\nhome = {_HOME}\n'
    )
    with pytest.raises(MeshNotFoundError, match="AMENT_PREFIX_PATH"):
        prepare_urdf(parse_definition(robot))
