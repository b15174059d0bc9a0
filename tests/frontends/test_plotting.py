"""plot_run writes a readable PNG for the adaptive and for other controllers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from coop_qp.api import run
from coop_qp.models.rigid_object import InertialParameters, box_inertia
from coop_qp.plotting import estimates_series, plot_run


@pytest.mark.parametrize(
    ("task", "controller"), [("adaptive_two_ur5", None), ("two_ur5_box", None)]
)
def test_plot_run_writes_a_png(task: str, controller: str | None, tmp_path: Path) -> None:
    """A short run gives one PNG (from the RunLog and from the RunResult alike)."""
    result = run(task, controller=controller, duration=0.2)
    paths = plot_run(result.log, tmp_path / "plots")
    assert len(paths) == 1 and paths[0].suffix == ".png"
    assert paths[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert paths[0].stat().st_size > 20_000
    assert plot_run(result, tmp_path / "again")[0].name == paths[0].name


def test_plot_run_rejects_other_objects(tmp_path: Path) -> None:
    """Anything but a RunLog or RunResult is refused with the type named."""
    with pytest.raises(TypeError, match="plot_run needs a RunLog or a RunResult, got dict."):
        plot_run({}, tmp_path)


def test_estimates_series_inverts_the_parameters() -> None:
    """Mass, com and inertia about the com come back from the 10 parameters."""
    body = InertialParameters(2.0, np.array([0.01, -0.02, 0.03]), box_inertia(2.0, [0.1, 0.2, 0.3]))
    m, c, inertia = estimates_series(body.as_vector()[None, :])
    assert m[0] == pytest.approx(2.0)
    np.testing.assert_allclose(c[0], body.com, atol=1e-14)
    np.testing.assert_allclose(inertia[0], body.inertia, atol=1e-12)
