"""The replay page (and the live page) really render: headless Chromium, WebGL on SwiftShader.

Needs Debian's ``chromium`` (``apt-get install -y chromium``); skipped, saying so, without it.
Each Chromium run takes a few seconds on two cores, hence ``slow``.
"""

from __future__ import annotations

import math
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest

from coop_qp.simulation.log import RunLog
from coop_qp.visualization import LiveViewer, demo_log, feed_log, write_html

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        CHROMIUM is None, reason="chromium is not installed (Debian: apt-get install -y chromium)"
    ),
]

FPS = 30.0
WIDTH, HEIGHT = 1000, 700
# The only flags Chromium runs with here, plus WebGL on SwiftShader (no GPU).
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
    f"--window-size={WIDTH},{HEIGHT}",
    "--virtual-time-budget=5000",
    "--run-all-compositor-stages-before-draw",
]


def chromium(url: str, screenshot: Path, dump_dom: bool = False) -> str:
    """Open ``url``, save a screenshot, and return the DOM after the scripts ran (if asked)."""
    with tempfile.TemporaryDirectory(prefix="chromium-") as profile:
        cmd = [CHROMIUM or "chromium", *FLAGS, f"--user-data-dir={profile}"]
        cmd += [f"--screenshot={screenshot}"] + (["--dump-dom"] if dump_dom else []) + [url]
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert screenshot.is_file(), out.stderr[-2000:]
    return out.stdout


def _pixels(path: Path) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB"), dtype=float) / 255.0


def _hsv(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hue [deg], saturation and value of an (H, W, 3) image in [0, 1]."""
    mx, mn = rgb.max(axis=-1), rgb.min(axis=-1)
    d = np.where(mx - mn > 1e-9, mx - mn, 1.0)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    h = (
        np.select([mx == r, mx == g], [((g - b) / d) % 6.0, (b - r) / d + 2.0], (r - g) / d + 4.0)
        * 60.0
    )
    s = np.where(mx > 0, (mx - mn) / np.where(mx > 0, mx, 1.0), 0.0)
    return h, s, mx


def _erode(mask: np.ndarray, steps: int = 1) -> np.ndarray:
    """3x3 erosion: keeps blobs (arms), removes one-pixel lines (the floor grid)."""
    for _ in range(steps):
        m = mask.copy()
        m[1:, :] &= mask[:-1, :]
        m[:-1, :] &= mask[1:, :]
        m[:, 1:] &= mask[:, :-1]
        m[:, :-1] &= mask[:, 1:]
        mask = m
    return mask


def classify(rgb: np.ndarray) -> dict[str, np.ndarray]:
    """Masks of the scene's parts by colour (see coop_qp.visualization.colors)."""
    h, s, v = _hsv(rgb)
    scene_area = np.zeros(rgb.shape[:2], dtype=bool)
    scene_area[30 : int(0.74 * rgb.shape[0]), :] = True  # not the GUI bar, not the legend box
    background = (s < 0.08) & (v > 0.84)
    return {
        "drawn": scene_area & ~background,
        "object": scene_area & (h > 18) & (h < 42) & (s > 0.6) & (v > 0.35),
        "force": scene_area & (h > 212) & (h < 236) & (s > 0.55) & (v > 0.3),
        "internal": scene_area & (h > 268) & (h < 300) & (s > 0.5) & (v > 0.3),
        "arm": scene_area & _erode((s < 0.2) & (v > 0.2) & (v < 0.75), 2),
        "background": background,
    }


@pytest.fixture(scope="module")
def replay(tmp_path_factory: pytest.TempPathFactory) -> tuple[RunLog, Path]:
    """A real 2 s closed-loop run of the default task (MuJoCo), written as a replay page."""
    from coop_qp.api import run

    log = run("two_panda_box", duration=2.0).log
    path = write_html(log, tmp_path_factory.mktemp("replay") / "replay.html", fps=FPS)
    return log, path


@pytest.fixture(scope="module")
def frame0(
    replay: tuple[RunLog, Path], tmp_path_factory: pytest.TempPathFactory
) -> tuple[str, Path]:
    """The DOM after the page's scripts ran, and a screenshot, at frame 0."""
    shot = tmp_path_factory.mktemp("shots") / "frame0.png"
    dom = chromium(replay[1].as_uri() + "#frame=0", shot, dump_dom=True)
    return dom, shot


def test_replay_renders_arms_object_and_arrows_with_the_runs_frames(
    replay: tuple[RunLog, Path], frame0: tuple[str, Path]
) -> None:
    """The page loads offline, has 1 + floor(duration * fps) frames, and draws every part."""
    log, _ = replay
    dom, shot = frame0
    body = re.search(r"<body([^>]*)>", dom)
    assert body, dom[:500]
    attrs = dict(re.findall(r'data-([a-z-]+)="([^"]*)"', body.group(1)))
    assert attrs.get("status") == "ready", attrs.get("error", attrs)
    expected = 1 + math.floor((log.t[-1] - log.t[0]) * FPS + 1e-9)
    assert expected == 60  # t = 0 ... 1.999 s at 30 fps
    assert attrs["frames"] == str(expected)  # keys per track, as three.js parsed them
    assert attrs["expected-frames"] == str(expected)
    assert int(attrs["tracks"]) > 20

    counts = {k: int(m.sum()) for k, m in classify(_pixels(shot)).items()}
    # Measured here (1000x700): drawn 69k (25k with the background and grid only), object
    # 16k, arms 20k, force arrows 730, internal-force arrows 450 pixels.
    assert counts["drawn"] > 45_000, counts  # not a blank canvas
    assert counts["object"] > 5000, counts
    assert counts["arm"] > 8000, counts
    assert counts["force"] > 300, counts


def test_replay_draws_internal_force_arrows(tmp_path: Path) -> None:
    """Squeezing forces are drawn (purple): a synthetic run with a 15-23 N squeeze, since the
    default task's internal force (about 1.4 N) is a few pixels long."""
    path = write_html(demo_log(duration=0.5), tmp_path / "demo.html", fps=FPS)
    chromium(path.as_uri() + "#frame=0", tmp_path / "demo.png")
    counts = {k: int(v.sum()) for k, v in classify(_pixels(tmp_path / "demo.png")).items()}
    assert counts["internal"] > 150, counts
    assert counts["force"] > 300, counts


def test_replay_animation_moves_the_object(
    replay: tuple[RunLog, Path], frame0: tuple[str, Path], tmp_path: Path
) -> None:
    """At the last frame the box is drawn elsewhere than at frame 0 (the task moves it
    0.15 m forward and turns it by then)."""
    chromium(replay[1].as_uri() + "#frame=59", tmp_path / "frame59.png")
    centres = []
    for shot in (frame0[1], tmp_path / "frame59.png"):
        mask = classify(_pixels(shot))["object"]
        assert mask.sum() > 5000
        centres.append(np.array(np.nonzero(mask)).mean(axis=1))
    assert np.linalg.norm(centres[0] - centres[1]) > 10  # pixels


def test_live_page_renders_the_streamed_scene(tmp_path: Path) -> None:
    """The live viewer's meshcat page (localhost server) shows the arms, the box and arrows."""
    log = demo_log(duration=0.2)
    viewer = LiveViewer(realtime_factor=None)
    feed_log(viewer, log)
    assert viewer.url.startswith("http://127.0.0.1:")
    chromium(viewer.url, tmp_path / "live.png")
    counts = {k: int(m.sum()) for k, m in classify(_pixels(tmp_path / "live.png")).items()}
    assert counts["drawn"] > 45_000, counts
    assert counts["object"] > 5000, counts
    assert counts["arm"] > 8000, counts
    assert counts["force"] > 300, counts
