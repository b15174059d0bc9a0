"""The simulated arms' link masses: MuJoCo's gravity torques after the scaling are those of the
nominal links weighted by their drawn factors; the controllers' Pinocchio models are
untouched."""

from __future__ import annotations

import mujoco
import numpy as np

from coop_qp.api import make_scene
from coop_qp.models.rigid_object import GRAVITY
from coop_qp.scenario.assembly import assemble
from coop_qp.scenario.task_file import load_scenario
from coop_qp.simulation.perturbations.link_masses import LinkMassScaling


def test_gravity_torques_follow_the_drawn_link_masses():
    """With 10 % link mass errors, MuJoCo's bias torques at rest equal
    -sum_b f_b m_b J_b^T g, summed over the nominal links' centres of mass (Jacobians of an
    unscaled copy of the scene); Pinocchio's g(q) (the controllers' model) stays the nominal
    one and differs from them; each inertia is scaled with its mass."""
    assembly = assemble(load_scenario("two_panda_box"))
    nominal = make_scene(assembly)
    scene = make_scene(assembly)
    robot = assembly.arms[0]
    g_model = robot.terms(robot.home, np.zeros(robot.nv)).g
    scaling = LinkMassScaling.draw(scene, 0.1, np.random.default_rng(3))
    assert len(scaling.bodies) == 2 * 10  # links 1-7, the hand and its two locked fingers
    assert np.std(scaling.factors) > 0.03
    scaling.apply(scene)

    for s in (nominal, scene):
        s.set_arm_state(0, robot.home)
        s.forward()
    dofs = nominal.arm_dofs[0]
    m, d = nominal.model, nominal.data
    expected = np.zeros(len(dofs))
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    for name, f in scaling.to_dict().items():
        if not name.startswith("arm0/"):
            continue
        b = m.body(name).id
        mujoco.mj_jacBodyCom(m, d, jacp, jacr, b)
        expected -= f * m.body_mass[b] * jacp[:, dofs].T @ GRAVITY
        np.testing.assert_allclose(scene.model.body_inertia[b], f * m.body_inertia[b])
    bias = scene.data.qfrc_bias[dofs]
    np.testing.assert_allclose(bias, expected, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(nominal.data.qfrc_bias[dofs], g_model, atol=1e-6)
    assert np.max(np.abs(bias - g_model)) > 0.05  # [N m] the arm differs from the model
    np.testing.assert_array_equal(robot.terms(robot.home, np.zeros(robot.nv)).g, g_model)
