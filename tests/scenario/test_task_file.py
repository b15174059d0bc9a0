"""Task files: the shipped ones load, and each kind of bad input gives an error that names
the file, the field, the problem and the fix."""

from __future__ import annotations

import re
import textwrap
from pathlib import Path

import pytest

from coop_qp.arms.robot import Robot
from coop_qp.exceptions import ScenarioError, UnknownFrameError, UnknownRobotError
from coop_qp.scenario.assembly import assemble
from coop_qp.scenario.task_file import known_tasks, load_scenario

GOOD = textwrap.dedent(
    """
    name = "t"
    duration = 1.0
    dt = 0.001

    [object]
    mass = 2.0
    size = [0.2, 0.3, 0.15]
    pose = { xyz = [0.45, 0.0, 0.35], rpy = [0.0, 0.0, 0.0] }

    [[robots]]
    name = "left"
    model = "panda"
    base = { xyz = [0.0, -0.5, 0.0], rpy = [0.0, 0.0, 0.0] }
    grasp = { xyz = [0.0, -0.15, 0.0], rpy = [-1.5708, 0.0, 0.0] }

    [[robots]]
    name = "right"
    model = "panda"
    base = { xyz = [0.0, 0.5, 0.0], rpy = [0.0, 0.0, 0.0] }
    grasp = { xyz = [0.0, 0.15, 0.0], rpy = [1.5708, 0.0, 0.0] }

    [trajectory]
    type = "hold"

    [controller]
    type = "augmented_object"
    allocator = "alpha"
    """
)


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "task.toml"
    path.write_text(text)
    return path


def _error(tmp_path: Path, text: str) -> str:
    path = _write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        assemble(load_scenario(path))
    message = str(info.value)
    assert message.startswith(str(path)), message
    return message


@pytest.mark.parametrize("name", known_tasks())
def test_shipped_tasks_load(name):
    """Every task in tasks/ validates."""
    scenario = load_scenario(name)
    assert scenario.ticks > 0 and len(scenario.arms) >= 2


def test_good_task_loads(tmp_path):
    """The reference task of these tests is valid and its q0 reach the grasps."""
    a = assemble(load_scenario(_write(tmp_path, GOOD)))
    assert len(a.q0) == 2


def test_malformed_toml(tmp_path):
    """Broken TOML names the file and the line."""
    msg = _error(tmp_path, GOOD.replace("duration = 1.0", "duration = = 1.0"))
    assert "not valid TOML" in msg and "line" in msg


def test_unknown_field_is_not_ignored(tmp_path):
    """A typo in a field name is an error that suggests the right name."""
    msg = _error(tmp_path, GOOD.replace("mass = 2.0", "mas = 2.0"))
    assert "field 'object.mas': unknown field. Did you mean 'mass'?" in msg
    msg = _error(tmp_path, GOOD.replace('allocator = "alpha"', 'allocator = "alpha"\nkpp = 3.0'))
    assert "field 'controller.kpp': unknown field. Did you mean 'kp'?" in msg


def test_wrong_type_or_shape(tmp_path):
    """Wrong types and shapes name the field, the value and what is expected."""
    msg = _error(tmp_path, GOOD.replace("mass = 2.0", 'mass = "heavy"'))
    assert "field 'object.mass': must be a number [kg], got 'heavy'" in msg
    msg = _error(tmp_path, GOOD.replace("size = [0.2, 0.3, 0.15]", "size = [0.2, 0.3]"))
    assert "field 'object.size': must be a list of 3 numbers [m], got [0.2, 0.3]" in msg
    msg = _error(tmp_path, GOOD.replace('type = "hold"', 'type = "spline"'))
    assert "field 'trajectory.type': got 'spline'; allowed: min_jerk, hold, sines." in msg


def test_non_positive_mass_and_bad_inertia(tmp_path):
    """A non-positive mass or a non-positive-definite inertia is refused with the value."""
    msg = _error(tmp_path, GOOD.replace("mass = 2.0", "mass = -1.0"))
    assert "field 'object.mass': must be positive [kg], got -1.0" in msg
    msg = _error(
        tmp_path,
        GOOD.replace(
            "mass = 2.0", "mass = 2.0\ninertia = [[0.1, 0, 0], [0, -0.1, 0], [0, 0, 0.1]]"
        ),
    )
    assert "field 'object': inertia must be positive definite" in msg
    msg = _error(tmp_path, GOOD.replace("mass = 2.0", "mass = 2.0\ninertia = [0.01, 0.01, 0.1]"))
    assert "triangle inequality" in msg


def test_unknown_robot_model(tmp_path):
    """An unknown model lists the known ones."""
    msg = _error(tmp_path, GOOD.replace('model = "panda"', 'model = "pandaa"', 1))
    assert "field 'robots[0].model': unknown robot model 'pandaa'; known: panda, ur5, xarm7." in msg
    with pytest.raises(
        UnknownRobotError,
        match=r"unknown robot model 'ur6'\. Known: panda, ur5, xarm7\. Did you mean 'ur5'\?",
    ):
        Robot("ur6")


def test_unknown_frame(tmp_path, monkeypatch):
    """A robot definition whose end-effector frame does not exist lists the frames."""
    folder = tmp_path / "robots"
    folder.mkdir()
    (folder / "panda_typo.toml").write_text(
        Path(__file__)
        .parents[2]
        .joinpath("robots", "panda.toml")
        .read_text()
        .replace('end_effector = "panda_hand_tcp"', 'end_effector = "panda_hnd"')
    )
    monkeypatch.setenv("COOP_QP_ROBOT_PATH", str(folder))
    with pytest.raises(
        UnknownFrameError,
        match=r"robot 'panda' has no frame 'panda_hnd'\. Known: .*Did you mean 'panda_hand'\?",
    ):
        Robot("panda_typo")


def test_unreachable_grasp(tmp_path):
    """A grasp out of reach says by how much it misses and what to change."""
    msg = _error(tmp_path, GOOD.replace("xyz = [0.0, -0.5, 0.0]", "xyz = [0.0, -2.5, 0.0]"))
    assert re.search(
        r"field 'robots\[0\]\.grasp': the grasp of robot 'left' is unreachable: .* misses it by [0-9.]+ mm",
        msg,
    )
    assert "Move the arm's base closer" in msg


def test_wrong_q0(tmp_path):
    """A given q0 that does not reach the grasp is refused."""
    text = GOOD.replace('name = "left"', 'name = "left"\nq0 = [0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.0]')
    msg = _error(tmp_path, text)
    assert "field 'robots[0].q0': puts the hand" in msg and "remove q0 to solve it by IK" in msg


def test_unknown_controller_and_allocator(tmp_path):
    """Unknown controller or allocator names list the known ones."""
    msg = _error(tmp_path, GOOD.replace('type = "augmented_object"', 'type = "magic"'))
    assert msg.endswith(
        "field 'controller.type': unknown controller 'magic'. "
        "Known: adaptive, augmented_object, qp, qp_minimax."
    )
    msg = _error(tmp_path, GOOD.replace('allocator = "alpha"', 'allocator = "alpah"'))
    assert msg.endswith(
        "field 'controller.allocator': unknown allocator 'alpah'. "
        "Known: alpha, alpha_load, equal, min_torque, non_squeezing, pinv, qp, qp_minimax. "
        "Did you mean 'alpha'?"
    )


def test_adaptive_controller_rejects_three_arms(tmp_path):
    """The two-arm adaptive controller on a three-arm task is rejected when the file is read."""
    text = (Path(__file__).parents[2] / "tasks" / "three_arm_box.toml").read_text()
    msg = _error(tmp_path, text.replace('type = "augmented_object"', 'type = "adaptive"'))
    assert msg.endswith(
        "field 'controller.type': the 'adaptive' controller handles at most 2 arms, the task "
        "has 3; choose another controller or remove arms."
    )


def test_missing_file():
    """A task that does not exist lists the shipped ones."""
    with pytest.raises(
        ScenarioError,
        match="no such task file. Give a path to a .toml file or one of: .*two_panda_box",
    ):
        load_scenario("no_such_task")


CONTACT = GOOD.replace(
    "rpy = [-1.5708, 0.0, 0.0] }", 'rpy = [-1.5708, 0.0, 0.0], type = "contact", friction = 0.5 }'
).replace("rpy = [1.5708, 0.0, 0.0] }", 'rpy = [1.5708, 0.0, 0.0], type = "contact" }')


def test_contact_grasps_parse_with_pad_defaults(tmp_path):
    """grasp.type = "contact" gives a pad: the friction given, a 6 x 6 cm rubber pad else."""
    scenario = load_scenario(_write(tmp_path, CONTACT))
    left, right = (a.pad for a in scenario.arms)
    assert left is not None and left.friction == 0.5 and left.size == (0.06, 0.06)
    assert right is not None and right.friction == 0.8
    assert load_scenario(_write(tmp_path, GOOD)).arms[0].pad is None  # weld by default


def test_contact_grasp_errors(tmp_path):
    """A pad off the box's faces, a pad field on a weld and a bad grasp type are named."""
    off = CONTACT.replace("xyz = [0.0, -0.15, 0.0]", "xyz = [0.0, -0.12, 0.0]")
    msg = _error(tmp_path, off)
    assert "field 'robots[0].grasp.xyz': a contact grasp puts the pad centre on a face" in msg
    weld = GOOD.replace("rpy = [1.5708, 0.0, 0.0] }", "rpy = [1.5708, 0.0, 0.0], friction = 0.5 }")
    msg = _error(tmp_path, weld)
    assert "field 'robots[1].grasp.friction': is a pad field: set type = \"contact\"" in msg
    msg = _error(tmp_path, CONTACT.replace('type = "contact" }', 'type = "glue" }'))
    assert "field 'robots[1].grasp.type': got 'glue'; allowed: weld, contact." in msg
    msg = _error(tmp_path, CONTACT.replace("friction = 0.5", "friction = -0.5"))
    assert "robots[0].grasp.friction" in msg


def test_adaptive_controller_refuses_friction_grasps(tmp_path):
    """The adaptive controller assumes welds: on pads the error names it and the choices."""
    msg = _error(tmp_path, CONTACT.replace('type = "augmented_object"', 'type = "adaptive"'))
    assert "field 'controller.type': the adaptive controller assumes rigid (weld) grasps" in msg


def test_a_pad_larger_than_its_face_is_refused(tmp_path):
    """A 30 x 25 cm pad on a 20 x 15 cm face (a footprint that does not exist) is named."""
    big = CONTACT.replace("friction = 0.5", "friction = 0.5, size = [0.30, 0.25]", 1)
    msg = _error(tmp_path, big)
    assert "field 'robots[0].grasp.size': the pad (0.3 x 0.25 m) centred at" in msg
    assert "reaches past the edge of the box face it is on" in msg


def test_toml_no_task_can_hold_is_a_scenario_error(tmp_path):
    """A 400-digit integer and 5000-deep arrays are ScenarioErrors naming the file."""
    for name, text in (
        ("big.toml", GOOD + "\n[extra]\nx = " + "9" * 400 + "\n"),
        ("deep.toml", "x = " + "[" * 5000 + "]" * 5000 + "\n" + GOOD),
    ):
        path = tmp_path / name
        path.write_text(text)
        with pytest.raises(ScenarioError, match=rf"^{path}: cannot be read as a task: "):
            load_scenario(path)


def test_user_folders_come_before_package_data_and_site_packages_is_not_searched(
    tmp_path, monkeypatch
):
    """Installed (no pyproject.toml beside the package), a name is looked up in the current
    folder, then COOP_QP_TASK_PATH, then the packaged copy; a stray tasks/ folder in
    site-packages is ignored."""
    import shutil

    from coop_qp.arms import catalog
    from coop_qp.scenario.task_file import find_task, task_search_path

    src = Path(__file__).resolve().parents[2] / "tasks" / "two_panda_box.toml"
    site = tmp_path / "site-packages"
    (site / "coop_qp" / "_data" / "tasks").mkdir(parents=True)
    (site / "tasks").mkdir()
    shutil.copy(src, site / "coop_qp" / "_data" / "tasks" / "two_panda_box.toml")
    shutil.copy(src, site / "tasks" / "two_panda_box.toml")  # the stray file
    mine = tmp_path / "mine"
    mine.mkdir()
    here = tmp_path / "here"
    here.mkdir()
    monkeypatch.setattr(catalog, "_PACKAGE_DIR", site / "coop_qp")
    monkeypatch.chdir(here)
    monkeypatch.delenv("COOP_QP_TASK_PATH", raising=False)
    assert task_search_path() == [site / "coop_qp" / "_data" / "tasks"]
    assert find_task("two_panda_box") == site / "coop_qp" / "_data" / "tasks" / "two_panda_box.toml"
    monkeypatch.setenv("COOP_QP_TASK_PATH", str(mine))
    shutil.copy(src, mine / "two_panda_box.toml")
    assert find_task("two_panda_box") == mine / "two_panda_box.toml"
    shutil.copy(src, here / "two_panda_box.toml")
    assert find_task("two_panda_box").resolve() == (here / "two_panda_box.toml").resolve()
    with pytest.raises(ScenarioError, match="add folders with COOP_QP_TASK_PATH"):
        find_task("no_such_task")


def test_robot_folders_of_the_user_come_first(tmp_path, monkeypatch):
    """COOP_QP_ROBOT_PATH comes before the checkout's robots/ and the packaged copy."""
    from coop_qp.arms.catalog import robot_search_path

    monkeypatch.setenv("COOP_QP_ROBOT_PATH", str(tmp_path))
    path = robot_search_path()
    assert path[0] == tmp_path and path[1] == Path(__file__).resolve().parents[2] / "robots"
