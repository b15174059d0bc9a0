"""The campaign report page: the tables and figures, the worst trials chosen by severity, and
the replays rendering in headless Chromium with no console message of the page."""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import pytest

import coop_qp
from coop_qp.status import StatusLimits
from coop_qp.studies.campaign import CampaignResult, from_records
from coop_qp.studies.campaign_report import render_report, worst_trials, write_campaign_report
from coop_qp.studies.sweep import Strategy

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--window-size=1200,2400",
    "--virtual-time-budget=8000",
    "--run-all-compositor-stages-before-draw",
    "--enable-logging=stderr",
    "--v=0",
]


def _records(statuses: list[str], peaks: list[float]) -> list[dict[str, Any]]:
    return [
        {"status": s, "peak_torque_ratio": p, "store_key": str(k)}
        for k, (s, p) in enumerate(zip(statuses, peaks, strict=True))
    ]


def test_worst_trial_is_the_most_severe_failure_else_the_largest_peak():
    """A diverged trial is worse than a saturated one whatever the peaks; with every trial
    ok, the largest peak torque ratio is the worst."""
    a, b = (
        Strategy("augmented_object", "alpha", "alpha"),
        Strategy("augmented_object", "equal", "equal"),
    )
    records = {
        "alpha": _records(["ok", "saturated", "diverged", "ok"], [0.9, 1.2, 0.5, 0.95]),
        "equal": _records(["ok", "ok", "ok", "ok"], [0.4, 0.7, 0.6, 0.1]),
    }
    result = from_records("t", [a, b], records, base_seed=20)
    worst = {w.strategy: (w.trial, w.seed, w.status) for w in worst_trials(result)}
    assert worst == {"alpha": (2, 22, "diverged"), "equal": (1, 21, "ok")}


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> CampaignResult:
    """Two strategies, two trials of 0.2 s, a torque threshold inside their spread."""
    store = tmp_path_factory.mktemp("report") / "runs.jsonl"
    return coop_qp.campaign(
        "perturbed_two_panda",
        2,
        store,
        seed=11,
        allocators="alpha,equal",
        duration=0.2,
        limits=StatusLimits(torque_ratio_max=0.388),
        progress=False,
    )


def test_page_without_replays_holds_the_tables_and_figures(small):
    """Both tables and the three figures (PNG data URIs); no replay, so nothing to run."""
    page = render_report(small, replays=False)
    assert page.count("<table>") == 2
    assert page.count('src="data:image/png;base64,') == 3
    assert "<iframe" not in page
    assert "McNemar" in page and "Wilson" in page


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed")
def test_report_renders_every_strategys_arms_in_chromium(small, tmp_path):
    """The page loads offline, every replay is ready and paused at t = 0, each draws the
    meshes of its arms, and the page logs nothing to the console (the GPU emulator's own
    performance notes aside)."""
    path = write_campaign_report(small, tmp_path / "report.html")
    groups = len({w.seed for w in worst_trials(small)})
    with tempfile.TemporaryDirectory(prefix="chromium-") as profile:
        cmd = [CHROMIUM or "chromium", *FLAGS, f"--user-data-dir={profile}", "--dump-dom"]
        cmd += [f"--screenshot={tmp_path / 'shot.png'}", path.as_uri()]
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stderr[-2000:]
    body = re.search(r"<body([^>]*)>", out.stdout)
    assert body, out.stdout[:500]
    attrs = dict(re.findall(r'data-([a-z-]+)="([^"]*)"', body.group(1)))
    assert attrs.get("status") == "ready", attrs.get("error", attrs)
    assert attrs["replays"] == str(groups * len(small.strategies))
    meshes = [int(n) for n in attrs["arm-meshes"].split(",")]
    assert len(meshes) == groups * len(small.strategies) and min(meshes) > 10, meshes
    console = [
        line
        for line in out.stderr.splitlines()
        if ":CONSOLE" in line and "GL Driver Message" not in line
    ]
    assert not console, console
    assert Path(tmp_path / "shot.png").stat().st_size > 10_000
