"""Friction pads in the web view: pyramids placed on the pads with the cone's aperture,
coloured by margin, in the live scene's frames and the HTML replay."""

from __future__ import annotations

import math

import numpy as np
import pytest

import coop_qp
from coop_qp.spatial import se3
from coop_qp.visualization import render_html
from coop_qp.visualization.animation import scene_for_log
from coop_qp.visualization.contact_view import SAFE_MARGIN, margin_colour, pyramid_placement


def three_cylinder_vertex(theta: float, y: float, radius: float) -> np.ndarray:
    """A vertex of three.js's CylinderGeometry (built along y, x = r sin t, z = r cos t)."""
    return np.array([radius * math.sin(theta), y, radius * math.cos(theta), 1.0])


def test_pyramid_apex_on_the_pad_and_section_along_the_pad_edges():
    """The unit pyramid's apex lands on the pad centre and its top corners at
    (+-mu_c h, +-mu_c h, h) in the pad frame, h = f_n / k."""
    mu_c, f_n, k = 0.5, 30.0, 100.0
    h = f_n / k
    pad = se3([0.4, -0.15, 0.35], [-1.5708, 0.3, 0.2]).homogeneous
    M = pyramid_placement(pad, f_n, k)
    to_pad = np.linalg.inv(pad) @ M
    apex = to_pad @ three_cylinder_vertex(0.0, -0.5, 0.0)
    np.testing.assert_allclose(apex[:3], 0.0, atol=1e-12)
    corners = np.array(
        [
            (to_pad @ three_cylinder_vertex(t, 0.5, math.sqrt(2) * mu_c))[:3]
            for t in (0, math.pi / 2, math.pi, 3 * math.pi / 2)
        ]
    )
    np.testing.assert_allclose(np.abs(corners[:, :2]), mu_c * h, atol=1e-12)
    np.testing.assert_allclose(corners[:, 2], h, atol=1e-12)


def test_margin_colour_goes_red_yellow_green():
    """Red at 0 and below (and NaN), yellow halfway, green from SAFE_MARGIN up."""
    red, green = margin_colour(0.0), margin_colour(SAFE_MARGIN)
    assert red[0] > 0.8 and red[1] < 0.2
    assert green[1] > 0.7 and green[0] < 0.2
    np.testing.assert_allclose(margin_colour(-0.3), red)
    np.testing.assert_allclose(margin_colour(1.0), green)
    np.testing.assert_allclose(margin_colour(float("nan")), red)
    yellow = margin_colour(0.5 * SAFE_MARGIN)
    assert yellow[0] > 0.9 and yellow[1] > 0.7


@pytest.mark.slow
def test_replay_of_a_contact_run_draws_the_pads():
    """A contact run's frames place a pyramid per pad at its contact frame, coloured by its
    margin, and the replay page carries those nodes."""
    log = coop_qp.run(
        "two_panda_pads", controller="augmented_object", allocator="qp", duration=0.05
    ).log
    scene = scene_for_log(log)
    assert scene.pyramid_friction == pytest.approx([0.8 / math.sqrt(2)] * 2)
    from coop_qp.visualization.animation import log_frames

    state = log_frames(log, 100.0).states[-1]
    frame = scene.frame(state)
    for a in range(2):
        path = f"{scene.contact_path(a)}/pyramid"
        pad = log.extra["contact_frame"][-1, a]
        apex = frame.transforms[path] @ three_cylinder_vertex(0.0, -0.5, 0.0)
        np.testing.assert_allclose(apex[:3], pad[:3, 3], atol=1e-9)
        np.testing.assert_allclose(frame.colours[path], margin_colour(0.2), atol=0.02)
    html = render_html(log)
    assert "contacts/left/pyramid" in html and "contacts/right/point0" in html
