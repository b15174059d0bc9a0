"""The rectangular pad's contact wrench cone: halfspace form against its span form (an LP)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

from coop_qp.models.contact import (
    ContactPad,
    cone_margin,
    contact_wrench_cone,
    default_squeeze,
    normal_row,
    span_generators,
    to_contact_frame,
    world_cone,
)
from coop_qp.spatial import se3


def in_span(G: np.ndarray, w: np.ndarray) -> bool:
    """``w`` is a non-negative combination of the columns of ``G`` (feasibility LP)."""
    res = linprog(np.zeros(G.shape[1]), A_eq=G, b_eq=w, bounds=(0, None), method="highs")
    return bool(res.status == 0)


def sample_wrenches(rng: np.random.Generator, X: float, Y: float, mu: float, n: int) -> np.ndarray:
    """Wrenches spread around the cone's boundary: f_z = 1, the rest scaled to the limits."""
    w = rng.uniform(-0.9, 0.9, size=(n, 6))
    w[:, 2] = 1.0
    w[:, :2] *= mu
    w[:, 3] *= Y
    w[:, 4] *= X
    w[:, 5] *= mu * (X + Y) * 0.7
    return w * rng.uniform(0.1, 50.0, size=(n, 1))


@pytest.mark.parametrize(("X", "Y", "mu"), [(0.03, 0.03, 0.8), (0.05, 0.015, 0.4)])
def test_halfspace_form_matches_span_form(X, Y, mu, rng):
    """H w <= 0 exactly where w is a non-negative combination of the corner pyramids' edges."""
    H = contact_wrench_cone(X, Y, mu)
    G = span_generators(X, Y, mu)
    w = sample_wrenches(rng, X, Y, mu, 400)
    inside = np.max(w @ H.T, axis=1) <= 0
    assert 0.1 < inside.mean() < 0.9  # both sides sampled
    tol = 1e-7 * np.linalg.norm(w, axis=1)
    for wk, ins, t in zip(w, inside, tol, strict=True):
        slack = float(np.max(H @ wk))
        if abs(slack) < t:
            continue  # on the boundary to rounding
        assert in_span(G, wk) == ins, (wk, slack)


def test_generators_lie_on_the_boundary():
    """Each span generator satisfies every row, and at least two rows with equality."""
    H = contact_wrench_cone(0.03, 0.02, 0.6)
    G = span_generators(0.03, 0.02, 0.6)
    values = H @ G
    assert np.all(values <= 1e-12)
    assert np.all(np.sum(np.abs(values) < 1e-12, axis=0) >= 2)


def test_margin_of_known_wrenches():
    """A pure push has margin 1, a push at the friction limit 0, a pull -1, and the margin
    is the shrink factor: a wrench on the boundary of the cone shrunk by m has margin m."""
    pad = ContactPad(size=(0.06, 0.04), friction=0.8)
    H = pad.cone()
    mu = pad.pyramid_friction
    assert cone_margin(H, [0, 0, 10, 0, 0, 0]) == pytest.approx(1.0)
    assert cone_margin(H, [mu * 10, 0, 10, 0, 0, 0]) == pytest.approx(0.0)
    assert cone_margin(H, [0, 0, 10, 0.02 * 10, 0, 0]) == pytest.approx(0.0)  # CoP at the edge
    assert cone_margin(H, [0, 0, -5, 0, 0, 0]) == -1.0
    assert cone_margin(H, [0.3 * mu * 10, 0, 10, 0, 0, 0]) == pytest.approx(0.7)
    # Yaw: tau_max = mu (X + Y) f_z at zero tangential force.
    assert cone_margin(H, [0, 0, 10, 0, 0, mu * 0.05 * 10]) == pytest.approx(0.0)
    assert cone_margin(H, [0, 0, 10, 0, 0, 1.1 * mu * 0.05 * 10]) < 0


def test_world_rows_equal_contact_rows_after_rotation(rng):
    """world_cone(H, R) w_world == H to_contact_frame(R, w_world); normal_row gives f_z."""
    H = ContactPad().cone()
    R = se3([0, 0, 0], rng.uniform(-3, 3, 3)).rotation
    w = rng.normal(size=(20, 6))
    np.testing.assert_allclose(w @ world_cone(H, R).T, to_contact_frame(R, w) @ H.T, atol=1e-12)
    np.testing.assert_allclose(w @ normal_row(R), to_contact_frame(R, w)[:, 2], atol=1e-12)


def test_default_squeeze_carries_the_weight_twice():
    """Two pads at the default squeeze carry twice the weight by friction (mu_c = mu/sqrt 2)."""
    pads = [ContactPad(), ContactPad()]
    f = default_squeeze(2.0, pads)
    assert 2 * pads[0].pyramid_friction * f == pytest.approx(2 * 2.0 * 9.81)


def test_pad_rejects_bad_values():
    """A non-positive size or friction is named with the expectation."""
    with pytest.raises(ValueError, match="pad friction must be a positive coefficient, got -0.1"):
        ContactPad(friction=-0.1)
    with pytest.raises(ValueError, match="pad size must be two positive edge lengths"):
        ContactPad(size=(0.06, 0.0))
