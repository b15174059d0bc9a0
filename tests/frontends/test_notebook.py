"""The quick-start notebook executes headless (nbclient) and each cell shows what it says:
short results as HTML tables, the per-tick frame, a figure as PNG, the saved logs, the live
view's page and the replay in cells."""

from __future__ import annotations

import base64
import re
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

NOTEBOOK = Path(__file__).resolve().parents[2] / "docs" / "notebooks" / "quickstart.ipynb"


def _output(nb: object, marker: str) -> dict:
    """The outputs of the one code cell whose source contains ``marker``, merged by type."""
    cells = [c for c in nb.cells if c.cell_type == "code" and marker in c.source]  # type: ignore[attr-defined]
    assert len(cells) == 1, marker
    merged: dict = {"stdout": ""}
    for out in cells[0].outputs:
        if out.output_type == "stream" and out.name == "stdout":
            merged["stdout"] += out.text
        elif "data" in out:
            merged.update(out.data)
    return merged


@pytest.mark.slow
def test_quickstart_notebook_runs_headless(tmp_path: Path) -> None:
    """Every cell runs without error in a fresh kernel, and the outputs are the short repr,
    HTML tables, a PNG figure, Parquet read back, the live page and the replay iframe."""
    nb = nbformat.read(NOTEBOOK, as_version=4)
    client = nbclient.NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    )
    client.execute()
    run = _output(nb, 'result = coop_qp.run("two_panda_box", duration=0.5)')
    assert run["text/plain"].startswith(
        "RunResult(task='two_panda_box', strategy='augmented_object/alpha', status='ok', "
        "ticks=500, "
    )
    assert len(run["text/plain"]) < 300
    assert "<table>" in run["text/html"] and "<td>left</td>" in run["text/html"]
    frame = _output(nb, "frame = result.log.to_frame()")
    for column in ("left.q3", "object.x", "right.fz"):
        assert f"<th>{column}</th>" in frame["text/html"]
    png = base64.b64decode(_output(nb, "plot_run(result)")["image/png"])
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000
    table = _output(nb, "comparison = compare(")
    assert "<td>alpha</td>" in table["text/html"] and "<td>equal</td>" in table["text/html"]
    assert _output(nb, "parquet = result.log.save")["stdout"] == "(500, 90) True\n"
    live = _output(nb, "viewer = LiveViewer(")["text/html"]
    assert re.search(r'<iframe src="http://127\.0\.0\.1:\d+/static/"', live), live
    replay = _output(nb, "replay_cell(result.log)")["text/html"]
    assert replay.startswith('<iframe srcdoc="&lt;!DOCTYPE html&gt;')
    assert "coop_qp replay: two_panda_box" in replay
