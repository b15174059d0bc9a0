"""plot_run returns matplotlib figures (PNG files only when asked) for the adaptive and for
other controllers, without touching the caller's backend or pyplot."""

from __future__ import annotations

import subprocess
import sys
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
    """A short run gives one Figure; with a folder also one PNG (from the RunLog and from the
    RunResult alike), without one no file."""
    from matplotlib.figure import Figure

    result = run(task, controller=controller, duration=0.2)
    figures = plot_run(result.log)
    assert len(figures) == 1 and isinstance(figures[0], Figure)
    assert len(figures[0].axes) == (5 if task.startswith("adaptive") else 3)
    assert list(tmp_path.iterdir()) == []
    plot_run(result.log, tmp_path / "plots")
    paths = list((tmp_path / "plots").iterdir())
    assert len(paths) == 1 and paths[0].suffix == ".png"
    assert paths[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert paths[0].stat().st_size > 20_000
    plot_run(result, tmp_path / "again")
    assert [p.name for p in (tmp_path / "again").iterdir()] == [paths[0].name]


def test_plot_run_leaves_the_backend_and_pyplot_alone(tmp_path: Path) -> None:
    """In a fresh process whose backend is svg, plot_run neither switches it nor imports
    pyplot, and the figure still renders to PNG."""
    log_path = run("two_ur5_box", duration=0.05).log.save(tmp_path / "run.npz")
    script = f"""
import sys, io, matplotlib
matplotlib.use("svg")
from coop_qp.plotting import plot_run
from coop_qp.simulation.log import RunLog
(fig,) = plot_run(RunLog.load({str(log_path)!r}))
buffer = io.BytesIO()
fig.savefig(buffer, format="png")
print(matplotlib.get_backend(), "matplotlib.pyplot" in sys.modules, buffer.getvalue()[:4])
"""
    out = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, check=True, timeout=300
    )
    assert out.stdout.split() == ["svg", "False", "b'\\x89PNG'"]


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


def test_the_figure_of_a_result_is_titled_with_the_runs_status() -> None:
    """A saturated run (a tight torque_ratio_max; the runner's own status is 'ok'): the
    figure of its RunResult says 'saturated' in its title; that of the bare RunLog, which
    knows only the runner's status, says no status."""
    result = run("two_panda_box", duration=0.02, overrides={"limits.torque_ratio_max": 0.2})
    assert result.metrics.status == "saturated" and result.log.status == "ok"
    judged = plot_run(result)[0].get_suptitle()
    assert judged.endswith(" -- saturated")
    assert "--" not in plot_run(result.log)[0].get_suptitle()
