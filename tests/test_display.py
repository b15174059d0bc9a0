"""Results print short (task, strategy, status, key figures) and show as HTML tables."""

from __future__ import annotations

import html.parser

import pytest

from coop_qp.api import RunResult, run
from coop_qp.studies.compare import compare
from coop_qp.studies.stress import Direction, StressResult
from coop_qp.studies.sweep import SweepResult


class _Cells(html.parser.HTMLParser):
    """The text of every table cell of an HTML fragment, and the tags that were opened."""

    def __init__(self) -> None:
        super().__init__()
        self.cells: list[str] = []
        self.tags: list[str] = []
        self._in_cell = False

    def handle_starttag(self, tag: str, attrs: object) -> None:
        self.tags.append(tag)
        self._in_cell = tag in ("td", "th")
        if self._in_cell:
            self.cells.append("")

    def handle_endtag(self, tag: str) -> None:
        self._in_cell = False

    def handle_data(self, data: str) -> None:
        if self._in_cell:
            self.cells[-1] += data


def _cells(text: str) -> _Cells:
    parser = _Cells()
    parser.feed(text)
    return parser


@pytest.fixture(scope="module")
def result() -> RunResult:
    return run("two_panda_box", duration=0.05)


def test_run_result_repr_is_short_and_names_the_run(result: RunResult) -> None:
    """repr(result) is a few hundred characters with the task, strategy, status and the
    largest position error in mm (the dataclass repr would print the whole log)."""
    text = repr(result)
    m = result.metrics
    assert len(text) < 300
    assert text.startswith(
        "RunResult(task='two_panda_box', strategy='augmented_object/alpha', status='ok', "
        "ticks=50, pos max "
    )
    assert f"pos max {m.position_error_max_m * 1e3:.3g} mm" in text
    assert f"peak |tau|/limit {m.peak_torque_ratio:.3f}" in text


def test_run_result_html_has_the_metrics_and_the_arms(result: RunResult) -> None:
    """_repr_html_ is a table with the status and the metrics, and one row per arm."""
    parsed = _cells(result._repr_html_())
    assert parsed.tags.count("table") == 2
    assert "ok" in parsed.cells and "left" in parsed.cells and "right" in parsed.cells
    assert f"{result.metrics.position_error_max_m * 1e3:.3g}" in parsed.cells
    peak = result.metrics.arms["left"].peak_torque_ratio
    assert f"{peak:.3f}" in parsed.cells


def test_compare_result_repr_and_html_list_every_strategy() -> None:
    """A comparison prints each strategy with its status in one short line and shows one
    table row per strategy."""
    res = compare("two_panda_box", allocators=["alpha", "equal"], duration=0.05)
    text = repr(res)
    assert text == ("CompareResult(task='two_panda_box', 2 strategies: alpha ok, equal ok)"), text
    parsed = _cells(res._repr_html_())
    assert parsed.cells.count("ok") == 2
    assert "alpha" in parsed.cells and "equal" in parsed.cells


def test_stress_and_sweep_results_print_their_findings(result: RunResult) -> None:
    """A stress result prints the field, the range and each limit; a sweep its run count by
    status; both stay short with hundreds of runs and escape their text in HTML."""
    row = {**result.metrics.to_dict(), "strategy": "augmented_object/alpha", "sweep_value": 2.0}
    stress = StressResult(
        task="two_panda_box",
        field="object.mass",
        lo=1.0,
        hi=30.0,
        direction=Direction.UP,
        tolerance=0.5,
        limits={"augmented_object/alpha": 12.25, "qp": None},
        bound_by={"augmented_object/alpha": "saturated", "qp": "tracking_lost"},
        runs=[row] * 300,
    )
    assert repr(stress) == (
        "StressResult(task='two_panda_box', field='object.mass', range=[1, 30] up, 300 runs, "
        "limits: augmented_object/alpha 12.25 (saturated), qp - (tracking_lost))"
    )
    cells = _cells(stress._repr_html_()).cells
    assert cells[3:6] == ["augmented_object/alpha", "12.25", "saturated"]
    sweep = SweepResult("object.mass", [row] * 299 + [{**row, "status": "<saturated>"}], 290, 10)
    assert repr(sweep) == (
        "SweepResult(field='object.mass', 300 runs (290 new, 10 cached): 299 ok, 1 <saturated>)"
    )
    assert "&lt;saturated&gt;" in sweep._repr_html_()
