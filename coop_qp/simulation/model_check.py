"""Check a robot definition: load it in Pinocchio and MuJoCo and compare the two models.

``coop-qp robots --check FILE`` runs :func:`check_robot` and prints :meth:`RobotCheck.report`.
The arm is put alone in the same MuJoCo scene a task uses (holding a small box), and at
seeded random states the mass matrix, the bias torques (Coriolis, centrifugal and gravity),
the gravity torques, the end-effector placement and its Jacobian are compared with
Pinocchio's. A difference above ``tolerance * max(1, largest entry)`` is a mismatch.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from coop_qp.arms.catalog import RobotDefinition, parse_definition, robot_definition
from coop_qp.arms.packages import prepare_urdf
from coop_qp.arms.robot import Robot
from coop_qp.bounds import MAX_STATES, MAX_VALUES, check_count
from coop_qp.exceptions import RobotDefinitionError
from coop_qp.models.rigid_object import RigidObject
from coop_qp.simulation.mujoco_scene import Scene
from coop_qp.text import safe_text

QUANTITIES = ("mass matrix", "bias torques", "gravity torques", "hand placement", "hand Jacobian")
_UNITS = {
    "mass matrix": "kg m^2",
    "bias torques": "N m",
    "gravity torques": "N m",
    "hand placement": "m, -",
    "hand Jacobian": "m, -",
}


@dataclass(frozen=True)
class Comparison:
    """Pinocchio against MuJoCo for one quantity over all sampled states.

    Attributes:
        quantity: one of :data:`QUANTITIES`.
        max_error: largest absolute entry difference (units of the quantity).
        scale: largest absolute entry of Pinocchio's value.
        worst_state: index of the sampled state with the largest relative difference.
        worst_joint: joint whose row (or column) holds that difference ("" for placements).
        ok: ``max_error <= tolerance * max(1, scale)``.
    """

    quantity: str
    max_error: float
    scale: float
    worst_state: int
    worst_joint: str
    ok: bool


@dataclass(frozen=True)
class Workspace:
    """Where the end-effector frame origin gets, from uniform samples within the limits.

    Attributes:
        samples: number of joint configurations (angles limited to [-pi, pi]).
        reach: largest distance from the base origin [m].
        lower: (3,) smallest coordinates [m], base frame.
        upper: (3,) largest coordinates [m], base frame.
    """

    samples: int
    reach: float
    lower: np.ndarray
    upper: np.ndarray


@dataclass(frozen=True)
class RobotCheck:
    """What :func:`check_robot` found about one robot definition."""

    robot: Robot
    urdf: Path
    package_dirs: tuple[Path, ...]
    continuous_joints: tuple[str, ...]
    states: int
    tolerance: float
    comparisons: tuple[Comparison, ...]
    workspace: Workspace
    hand_home: np.ndarray  # (4, 4) end-effector placement at home, base frame

    @property
    def ok(self) -> bool:
        """True when every compared quantity agrees."""
        return all(c.ok for c in self.comparisons)

    @property
    def mismatches(self) -> list[Comparison]:
        """The quantities that disagree."""
        return [c for c in self.comparisons if not c.ok]

    def report(self) -> str:
        """A human-readable report (what the CLI prints)."""
        r, d = self.robot, self.robot.definition
        lim = r.limits
        frame = r.model.frames[r.ee_frame]
        link = r.model.frames[frame.parentFrame].name if frame.type != pin.FrameType.BODY else ""
        lines = [
            f"robot {d.name!r}: {safe_text(d.description) or '(no description)'}",
            f"  definition  {d.source}",
            f"  URDF        {self.urdf}",
            f"  packages    {', '.join(str(p) for p in self.package_dirs) or '(none)'}",
            f"  joints      {r.nv} actuated; locked: {', '.join(d.locked_joints) or 'none'}; "
            f"continuous: {', '.join(self.continuous_joints) or 'none'}",
            f"    {'joint':<26} {'lower':>9} {'upper':>9} {'velocity':>9} {'torque':>9}",
        ]
        for k, name in enumerate(r.joint_names):
            lines.append(
                f"    {safe_text(name):<26} {lim.position_lower[k]:9.4g} "
                f"{lim.position_upper[k]:9.4g} {lim.velocity[k]:9.4g} {lim.torque[k]:9.4g}"
            )
        lines.append("    (rad or m; rad/s or m/s; N m or N)")
        xyz = self.hand_home[:3, 3]
        on = f" on link {link!r}" if link else ""
        lines.append(
            f"  end effector {d.end_effector!r}{on}; at home: xyz = "
            f"[{xyz[0]:.3f}, {xyz[1]:.3f}, {xyz[2]:.3f}] m in the base frame"
        )
        w = self.workspace
        lines.append(
            f"  workspace   reach {w.reach:.3f} m from the base; box x [{w.lower[0]:.2f}, "
            f"{w.upper[0]:.2f}] y [{w.lower[1]:.2f}, {w.upper[1]:.2f}] z [{w.lower[2]:.2f}, "
            f"{w.upper[2]:.2f}] m ({w.samples} random configurations)"
        )
        lines.append(
            f"  Pinocchio vs MuJoCo at {self.states} random states "
            f"(tolerance {self.tolerance:g} x max(1, largest entry)):"
        )
        for c in self.comparisons:
            joint = f", joint {c.worst_joint!r}" if c.worst_joint else ""
            where = f" (state {c.worst_state}{joint})"
            lines.append(
                f"    {c.quantity:<16} max |diff| {c.max_error:9.2e} [{_UNITS[c.quantity]}]  "
                f"{'ok' if c.ok else 'MISMATCH' + where}"
            )
        lines.append("  result: " + ("ok" if self.ok else "MISMATCH"))
        return "\n".join(lines)


def load_definition(file_or_name: str | Path) -> RobotDefinition:
    """A definition from a ``.toml`` file path, or by robot name from the search path."""
    path = Path(file_or_name)
    if path.suffix == ".toml" or path.is_file():
        if not path.is_file():
            raise RobotDefinitionError(f"robot file {path} does not exist.")
        return parse_definition(path)
    return robot_definition(str(file_or_name))


def _random_states(
    robot: Robot, count: int, rng: np.random.Generator
) -> list[tuple[np.ndarray, np.ndarray]]:
    lo = np.maximum(robot.limits.position_lower, -np.pi)
    hi = np.minimum(robot.limits.position_upper, np.pi)
    return [(rng.uniform(lo, hi), rng.normal(0.0, 1.0, robot.nv)) for _ in range(count)]


def compare_with_mujoco(
    robot: Robot,
    scene: Scene,
    states: list[tuple[np.ndarray, np.ndarray]],
    tolerance: float = 1e-9,
) -> tuple[Comparison, ...]:
    """Compare Pinocchio's terms of ``robot`` with arm 0 of ``scene`` at each (q [rad], qd [rad/s]).

    Args:
        robot: the arm (Pinocchio side).
        scene: a MuJoCo scene whose arm 0 is ``robot``.
        states: joint positions and velocities to compare at.
        tolerance: relative tolerance, see the module docstring.
    """
    m = scene.model
    d = mujoco.MjData(m)
    d.qpos[:] = scene.data.qpos
    dofs, qpos = scene.arm_dofs[0], scene.arm_qpos[0]
    body = m.body(scene.prefixes[0] + scene._hand_body_name(robot)).id
    offset = scene._hand_offset(robot)
    errors: dict[str, list[tuple[float, float, int]]] = {q: [] for q in QUANTITIES}
    M = np.zeros((m.nv, m.nv))
    for q, qd in states:
        terms = robot.terms(q, qd)
        d.qpos[qpos], d.qvel[:] = q, 0.0
        mujoco.mj_forward(m, d)
        gravity = d.qfrc_bias[dofs].copy()
        d.qvel[dofs] = qd
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, M)
        pose = pin.SE3(d.xmat[body].reshape(3, 3), d.xpos[body].copy()) * offset
        jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        mujoco.mj_jac(m, d, jp, jr, pose.translation, body)
        pairs = {
            "mass matrix": (M[np.ix_(dofs, dofs)], terms.A),
            "bias torques": (d.qfrc_bias[dofs], terms.b + terms.g),
            "gravity torques": (gravity, terms.g),
            "hand placement": (pose.homogeneous, terms.pose.homogeneous),
            "hand Jacobian": (np.vstack([jp, jr])[:, dofs], terms.J),
        }
        for name, (mj, pn) in pairs.items():
            diff = np.abs(np.asarray(mj) - np.asarray(pn))
            flat = int(np.argmax(diff))
            joint = flat if diff.ndim == 1 else int(np.unravel_index(flat, diff.shape)[-1])
            errors[name].append((float(diff.max()), float(np.abs(pn).max()), joint))
    out = []
    for name in QUANTITIES:
        rows = errors[name]
        worst = max(range(len(rows)), key=lambda k: rows[k][0] / max(1.0, rows[k][1]))
        max_error = max(e for e, _, _ in rows)
        scale = max(s for _, s, _ in rows)
        placement = name == "hand placement"
        joint_name = "" if placement else robot.joint_names[rows[worst][2]]
        ok = all(e <= tolerance * max(1.0, s) for e, s, _ in rows)
        out.append(Comparison(name, max_error, scale, worst, joint_name, ok))
    return tuple(out)


def _workspace(robot: Robot, samples: int, rng: np.random.Generator) -> Workspace:
    lo = np.maximum(robot.limits.position_lower, -np.pi)
    hi = np.minimum(robot.limits.position_upper, np.pi)
    points = np.array([robot.frame_pose(rng.uniform(lo, hi)).translation for _ in range(samples)])
    return Workspace(
        samples=samples,
        reach=float(np.linalg.norm(points, axis=1).max()),
        lower=points.min(axis=0),
        upper=points.max(axis=0),
    )


def check_robot(
    file_or_name: str | Path | RobotDefinition,
    states: int = 20,
    seed: int = 0,
    tolerance: float = 1e-9,
    workspace_samples: int = 2000,
) -> RobotCheck:
    """Load a robot in Pinocchio and MuJoCo and compare them (see the module docstring).

    Args:
        file_or_name: a robot ``.toml`` file, a robot name, or a parsed definition.
        states: number of seeded random states (q within the limits, angles in [-pi, pi];
            qd ~ N(0, 1) rad/s) to compare at.
        seed: random seed.
        tolerance: relative tolerance of the comparison.
        workspace_samples: configurations sampled for the workspace estimate.

    Raises:
        CoopQPError: the definition, the URDF or a mesh is bad (the message says which), or
            MuJoCo cannot load the model. A mismatch is reported, not raised.
        OptionError: ``states`` or ``workspace_samples`` is not a count from 1 to
            :data:`~coop_qp.bounds.MAX_STATES` (:data:`~coop_qp.bounds.MAX_VALUES`).
    """
    states = check_count("states", states, 1, MAX_STATES, "A few tens of states suffice.")
    workspace_samples = check_count("workspace_samples", workspace_samples, 1, MAX_VALUES)
    if isinstance(file_or_name, RobotDefinition):
        definition = file_or_name
    else:
        definition = load_definition(file_or_name)
    prepared = prepare_urdf(definition)
    robot = Robot(definition)
    home_pose = robot.frame_pose(robot.home)
    obj = RigidObject.box(0.5, [0.05, 0.05, 0.05])
    scene = Scene([robot], obj, home_pose, [pin.SE3.Identity()])
    rng = np.random.default_rng(seed)
    comparisons = compare_with_mujoco(robot, scene, _random_states(robot, states, rng), tolerance)
    return RobotCheck(
        robot=robot,
        urdf=prepared.path,
        package_dirs=prepared.package_dirs,
        continuous_joints=tuple(
            j for j in prepared.continuous_joints if j not in definition.locked_joints
        ),
        states=states,
        tolerance=tolerance,
        comparisons=comparisons,
        workspace=_workspace(robot, workspace_samples, rng),
        hand_home=home_pose.homogeneous,
    )
