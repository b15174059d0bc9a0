"""Drawn beliefs: the configured distribution over many draws, always a rigid body."""

from __future__ import annotations

import numpy as np
import pytest

from coop_qp.models.rigid_object import InertialParameters, box_inertia
from coop_qp.scenario.perturbations import Perturbations
from coop_qp.simulation.perturbations.beliefs import draw_belief, pseudo_inertia

SIZE = np.array([0.2, 0.3, 0.15])
NOMINAL = InertialParameters(2.0, np.array([0.01, 0.0, -0.02]), box_inertia(2.0, SIZE))


def _draws(n: int = 4000, **params) -> list[InertialParameters]:
    rng = np.random.default_rng(7)
    p = Perturbations(**params)
    return [draw_belief(NOMINAL, SIZE, p, rng) for _ in range(n)]


def test_mass_has_the_configured_relative_std():
    """A 10 % mass error: the drawn masses have mean m and std 0.1 m (4000 draws); the inertia
    follows the mass (the same box, heavier or lighter)."""
    draws = _draws(object_mass_error=0.1)
    m = np.array([d.mass for d in draws])
    assert np.mean(m) == pytest.approx(2.0, abs=4 * 0.2 / np.sqrt(m.size))
    assert np.std(m) == pytest.approx(0.2, rel=0.05)
    for d in draws[:20]:
        np.testing.assert_allclose(d.inertia, NOMINAL.inertia * d.mass / 2.0, rtol=1e-12)
        np.testing.assert_array_equal(d.com, NOMINAL.com)


def test_com_has_the_configured_std_and_stays_inside_the_box():
    """A 5 mm centre-of-mass error: per axis std 5 mm around the nominal one; a 0.1 m error
    still draws every centre of mass inside the box."""
    c = np.array([d.com for d in _draws(object_com_error_m=0.005)])
    np.testing.assert_allclose(np.mean(c, axis=0), NOMINAL.com, atol=4 * 0.005 / np.sqrt(len(c)))
    np.testing.assert_allclose(np.std(c, axis=0), 0.005, rtol=0.05)
    wide = np.array([d.com for d in _draws(500, object_com_error_m=0.1)])
    assert np.all(np.abs(wide) < SIZE / 2)


def test_inertia_draws_are_rigid_bodies():
    """A 10 % inertia error: each principal moment has relative std 0.1 (the triangle
    inequality redraws under 1 % of the draws); at 30 % every drawn pseudo-inertia is still
    positive definite (the redraws narrow the spread near the inequality's bound)."""
    draws = _draws(object_inertia_error=0.1, object_mass_error=0.1, object_com_error_m=0.01)
    moments = np.array([np.diag(d.inertia) / (d.mass / 2.0) for d in draws])
    rel = moments / np.diag(NOMINAL.inertia) - 1
    np.testing.assert_allclose(np.mean(rel, axis=0), 0.0, atol=4 * 0.1 / np.sqrt(len(rel)))
    np.testing.assert_allclose(np.std(rel, axis=0), 0.1, rtol=0.05)
    for d in _draws(1000, object_inertia_error=0.3, object_com_error_m=0.02):
        assert np.linalg.eigvalsh(pseudo_inertia(d))[0] > 0


def test_no_error_keeps_the_nominal_belief():
    """Zero errors draw the nominal belief exactly."""
    (d,) = _draws(1)
    assert d.mass == NOMINAL.mass
    np.testing.assert_array_equal(d.com, NOMINAL.com)
    np.testing.assert_array_equal(d.inertia, NOMINAL.inertia)
