"""A run as one self-contained HTML page: opens in a browser with no server and no network.

The page holds meshcat's viewer bundle (three.js included) inline, the scene and the
animation as meshcat commands in JSON, and the binary buffers (meshes, animation tracks)
as base64 blobs, each stored once however many nodes use it (both arms of one model share
their meshes; all tracks share one time axis). A short script revives the blobs into typed
arrays and feeds the commands to the viewer's ``handle_command``: the same commands the
live viewer sends through the meshcat server.

The page reports on ``<body>``: ``data-status`` (``ready`` or ``error``, with
``data-error``), ``data-frames`` (the number of keys of the animation tracks as three.js
parsed them: every track has the same), ``data-fps`` and ``data-tracks``. Opening it with
``#frame=K`` pauses the animation at frame K (0-based).
"""

from __future__ import annotations

import base64
import html
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from coop_qp.outputs import atomic_write_text
from coop_qp.simulation.log import RunLog
from coop_qp.visualization import colors
from coop_qp.visualization import threejs as js
from coop_qp.visualization._meshcat import viewer_javascript
from coop_qp.visualization.animation import DEFAULT_FPS, log_commands
from coop_qp.visualization.contact_view import SAFE_MARGIN, margin_colour
from coop_qp.visualization.meshcat_scene import LEGEND_ARROW_LENGTH, SceneStyle

_LOADER = r"""
(function () {
  "use strict";
  const body = document.body;
  const TYPED = {Uint8Array, Uint16Array, Int32Array, Uint32Array, Float32Array};
  try {
    const fps = Number(body.dataset.fps);
    const blobs = JSON.parse(document.getElementById("coop-qp-blobs").textContent).map((s) => {
      const bin = atob(s);
      const bytes = new Uint8Array(bin.length);
      for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
      return bytes;
    });
    const commands = JSON.parse(document.getElementById("coop-qp-commands").textContent,
      (key, v) => (v !== null && typeof v === "object" && v.$blob !== undefined)
        ? new TYPED[v.$typed](blobs[v.$blob].slice().buffer) : v);
    const viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
    window.viewer = viewer;
    for (const cmd of commands) viewer.handle_command(cmd);
    const animator = viewer.animator;
    const counts = new Set();
    let tracks = 0;
    for (const action of animator.actions) {
      for (const track of action.getClip().tracks) { counts.add(track.times.length); tracks++; }
    }
    body.dataset.tracks = String(tracks);
    const nFrames = counts.size === 1 ? [...counts][0] : 0;
    body.dataset.frames = nFrames ? String(nFrames) : "inconsistent:" + [...counts].join(",");
    const match = /frame=(\d+)/.exec(location.hash);
    if (match) {
      animator.pause();
      animator.seek(Math.min(Number(match[1]), Math.max(nFrames - 1, 0)) / fps);
      animator.display_progress(Math.min(Number(match[1]), Math.max(nFrames - 1, 0)) / fps);
    }
    const clock = document.getElementById("coop-qp-clock");
    const t0 = Number(body.dataset.t0);
    const tick = () => {
      const k = Math.min(Math.round(animator.time * fps), Math.max(nFrames - 1, 0));
      clock.textContent =
        "t = " + (t0 + k / fps).toFixed(3) + " s   frame " + (k + 1) + " / " + nFrames;
      requestAnimationFrame(tick);
    };
    tick();
    body.dataset.status = "ready";
  } catch (err) {
    body.dataset.status = "error";
    body.dataset.error = String((err && err.stack) || err);
    throw err;
  }
})();
"""

_STYLE = """
body { margin: 0; font-family: sans-serif; }
#meshcat-pane { width: 100vw; height: 100vh; overflow: hidden; }
#coop-qp-legend { position: absolute; left: 8px; bottom: 8px; padding: 6px 10px;
  background: rgba(255, 255, 255, 0.85); border-radius: 4px; font-size: 12px;
  line-height: 1.5; color: #222; pointer-events: none; }
#coop-qp-legend .sw { display: inline-block; width: 22px; height: 10px; margin-right: 6px;
  vertical-align: middle; }
#coop-qp-clock { font-family: monospace; }
"""


def _css(colour: int) -> str:
    return f"#{colour:06x}"


def _legend(log: RunLog, newtons_per_metre: float) -> str:
    e = html.escape
    ref = LEGEND_ARROW_LENGTH * newtons_per_metre
    ratio = ", ".join(_css(colors.rgb_to_hex(c)) for c in colors.torque_ratio_colours([0, 0.5, 1]))
    rows = [
        f"<b>{e(log.task)}</b> &middot; {e(log.controller)} &middot; {e(log.allocator)}"
        f" &middot; status: {e(log.status)}",
        f'<span class="sw" style="background:{_css(colors.OBJECT_COLOUR)}"></span>object',
        f'<span class="sw" style="background:{_css(colors.FORCE_COLOUR)}"></span>'
        f"force of each hand on the object",
        f'<span class="sw" style="background:{_css(colors.INTERNAL_COLOUR)}"></span>'
        f"its internal (squeezing) part",
        f'<span class="sw" style="background:{_css(colors.REFERENCE_COLOUR)}"></span>'
        f"scale: arrow length = |f| / {newtons_per_metre:g} N/m (black arrow: "
        f"{LEGEND_ARROW_LENGTH:g} m = {ref:g} N)",
        f'<span class="sw" style="background:linear-gradient(to right,{ratio})"></span>'
        f"joint rings: |&tau;| / &tau;<sub>max</sub> from 0 to &ge; 1 (peak since last frame)",
        "triads: object and grasp frames (x red, y green, z blue); pale: desired object frame",
    ]
    if "contact_margin" in log.extra:
        margin = ", ".join(
            _css(colors.rgb_to_hex(margin_colour(m))) for m in (0.0, 0.5 * SAFE_MARGIN, SAFE_MARGIN)
        )
        rows.append(
            f'<span class="sw" style="background:linear-gradient(to right,{margin})"></span>'
            f"friction pyramids (height f<sub>n</sub> / k): margin to the cone 0 (slipping) "
            f"to &ge; {SAFE_MARGIN:g}; dark dots: contact points, thin arrows their forces"
        )
    if "push_force_N" in log.extra:
        rows.append(
            f'<span class="sw" style="background:{_css(colors.PUSH_COLOUR)}"></span>'
            f"a push on the object ([perturbations] pushes), ending where it acts"
        )
    rows.append('<span id="coop-qp-clock"></span>')
    return "<br>".join(rows)


def _round(x: Any) -> Any:
    """Floats to 7 significant digits (float32 precision): shorter JSON, same picture."""
    if isinstance(x, float):
        return float(f"{x:.7g}")
    if isinstance(x, dict):
        return {k: _round(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_round(v) for v in x]
    return x


class _Blobs:
    """Typed arrays to base64 blobs, each distinct byte string stored once."""

    def __init__(self) -> None:
        self.index: dict[bytes, int] = {}
        self.encoded: list[str] = []

    def encode(self, x: Any) -> Any:
        if isinstance(x, np.ndarray):
            data = x.tobytes()
            i = self.index.get(data)
            if i is None:
                i = self.index[data] = len(self.encoded)
                self.encoded.append(base64.b64encode(data).decode("ascii"))
            return {"$typed": js.TYPED_ARRAYS[x.dtype][0], "$blob": i}
        if isinstance(x, dict):
            return {k: self.encode(v) for k, v in x.items()}
        if isinstance(x, list | tuple):
            return [self.encode(v) for v in x]
        if isinstance(x, np.generic):
            return x.item()
        return x


def _script_json(value: Any) -> str:
    """JSON safe inside a ``<script>`` element."""
    text = json.dumps(value, separators=(",", ":"), allow_nan=False)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def render_html(
    log: RunLog, fps: float = DEFAULT_FPS, style: SceneStyle | None = None, title: str | None = None
) -> str:
    """The replay page of ``log`` as a string (see the module docstring).

    Args:
        log: the run.
        fps: animation frames per second of simulated time [1/s]; the page has
            ``1 + floor(duration * fps)`` frames.
        style: drawing options; by default forces are scaled to fit (1-2-5 N/m).
        title: page title (default: the task name).
    """
    scene, frames, commands = log_commands(log, fps, style)
    blobs = _Blobs()
    encoded = _round(blobs.encode(commands))
    title = title if title is not None else f"coop_qp replay: {log.task}"
    return (
        '<!DOCTYPE html>\n<html>\n<head>\n<meta charset="utf-8">\n'
        f"<title>{html.escape(title)}</title>\n<style>{_STYLE}</style>\n</head>\n"
        f'<body data-status="loading" data-fps="{frames.fps:g}" data-t0="{frames.times[0]:g}"'
        f' data-expected-frames="{frames.count}">\n'
        '<div id="meshcat-pane"></div>\n'
        f'<div id="coop-qp-legend">{_legend(log, scene.style.newtons_per_metre)}</div>\n'
        f"<script>\n{viewer_javascript()}\n</script>\n"
        f'<script type="application/json" id="coop-qp-blobs">{_script_json(blobs.encoded)}'
        "</script>\n"
        f'<script type="application/json" id="coop-qp-commands">{_script_json(encoded)}'
        "</script>\n"
        f"<script>{_LOADER}</script>\n</body>\n</html>\n"
    )


@dataclass(frozen=True)
class ReplayCell:
    """A run's replay page for a notebook cell: an iframe holding the whole page.

    Unlike the live view, it needs no server: the notebook file carries the page (a few MB:
    the meshcat viewer and the arm meshes), so it plays offline and in a saved notebook.

    Attributes:
        page: the page of :func:`render_html`.
        height: the cell's height [px].
    """

    page: str
    height: int = 480

    def __repr__(self) -> str:
        return f"ReplayCell(page of {len(self.page):,} characters, height={self.height})"

    def _repr_html_(self) -> str:
        return (
            f'<iframe srcdoc="{html.escape(self.page, quote=True)}" '
            f'style="width: 100%; height: {int(self.height)}px; border: none"></iframe>'
        )


def replay_cell(
    log: RunLog, height: int = 480, fps: float = DEFAULT_FPS, style: SceneStyle | None = None
) -> ReplayCell:
    """The replay page of ``log`` to show in a notebook cell (make it the cell's last line).

    Args:
        log: the run.
        height: the cell's height [px].
        fps, style: as for :func:`render_html`.
    """
    return ReplayCell(render_html(log, fps=fps, style=style), height)


def write_html(
    log: RunLog,
    path: str | Path,
    fps: float = DEFAULT_FPS,
    style: SceneStyle | None = None,
    title: str | None = None,
) -> Path:
    """Write the replay page of ``log`` to ``path`` (see :func:`render_html`); returns the path.

    The page is written under a temporary name beside ``path`` and renamed into place.
    """
    path = Path(path)
    text = render_html(log, fps=fps, style=style, title=title)
    atomic_write_text(path, text)
    return path
