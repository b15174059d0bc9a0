"""``coop-qp campaign --html``: the campaign as one self-contained page (no server, offline).

The page holds the strategy table and the paired comparison, the campaign figures
(:func:`coop_qp.plotting.campaign_figures`) as PNG data URIs, and, for each strategy, the
replay of its worst trial side by side with every other strategy on the same seed. The
store keeps metrics, not logs, so those trials are run again here (a run is deterministic
given its seed; the page says when a rerun's status differs from the stored one). Each replay
is the page of :func:`coop_qp.visualization.render_html` in an ``iframe``; one set of
controls (play, pause, a scrubber) drives every replay's animation to the same time.

The worst trial of a strategy is a failed trial of the most severe status (the order of
:data:`coop_qp.status.SEVERITY`), the one with the largest peak torque ratio among them,
else, when every trial is ok, the trial with the largest peak torque ratio. Strategies whose
worst trials share a seed share one row.

The page reports on ``<body>``: ``data-status`` (``ready`` once every replay has loaded and
is paused at t = 0, ``error`` with ``data-error``), ``data-replays`` (their count) and
``data-arm-meshes`` (per replay, the meshes drawn under its arms, comma-separated).
"""

from __future__ import annotations

import base64
import html
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from coop_qp.outputs import atomic_write_text
from coop_qp.status import SEVERITY, RunStatus
from coop_qp.studies.campaign import CampaignResult

_SCRIPT = r"""
(function () {
  "use strict";
  const body = document.body;
  const frames = [...document.querySelectorAll("iframe.coop-qp-replay")];
  const slider = document.getElementById("coop-qp-time");
  const label = document.getElementById("coop-qp-time-label");
  const button = document.getElementById("coop-qp-play");
  let t = 0, playing = false, last = null, duration = 0;
  const animators = () => frames.map((f) => f.contentWindow.viewer.animator);
  function show(time) {
    t = Math.max(0, Math.min(time, duration));
    for (const a of animators()) { a.seek(t); a.display_progress(t); }
    slider.value = String(t);
    label.textContent = "t = " + (Number(body.dataset.t0) + t).toFixed(3) + " s";
  }
  function step(now) {
    if (!playing) return;
    if (last !== null) show(t + (now - last) / 1000);
    last = now;
    if (t >= duration) { playing = false; button.textContent = "play"; return; }
    requestAnimationFrame(step);
  }
  function play() {
    if (t >= duration) show(0);
    playing = true; last = null; button.textContent = "pause";
    requestAnimationFrame(step);
  }
  function pause() { playing = false; button.textContent = "play"; }
  function armMeshes(f) {
    const w = f.contentWindow;
    let n = 0;
    for (const name of JSON.parse(f.dataset.arms)) {
      const node = w.viewer.scene_tree.find(["meshcat", "coop_qp", "arms", name]);
      node.object.traverse((o) => { if (o.isMesh && o.visible) n++; });
    }
    return n;
  }
  function start() {
    try {
      const failed = frames.filter((f) => f.contentDocument.body.dataset.status === "error");
      if (failed.length) throw new Error(failed[0].contentDocument.body.dataset.error);
      duration = Math.min(...animators().map((a) => a.duration));
      for (const a of animators()) a.pause();
      slider.max = String(duration);
      slider.addEventListener("input", () => { pause(); show(Number(slider.value)); });
      button.addEventListener("click", () => (playing ? pause() : play()));
      show(0);
      body.dataset.replays = String(frames.length);
      body.dataset.armMeshes = frames.map(armMeshes).join(",");
      body.dataset.status = "ready";
    } catch (err) {
      body.dataset.status = "error";
      body.dataset.error = String((err && err.stack) || err);
      throw err;
    }
  }
  function poll() {
    const states = frames.map((f) => f.contentDocument && f.contentDocument.body
      && f.contentDocument.body.dataset.status);
    if (states.every((s) => s === "ready" || s === "error")) start();
    else setTimeout(poll, 50);
  }
  if (!frames.length) { body.dataset.replays = "0"; body.dataset.status = "ready"; }
  else poll();
})();
"""

_STYLE = """
body { font-family: sans-serif; margin: 16px; color: #222; }
table { border-collapse: collapse; margin: 8px 0 16px 0; font-size: 13px; }
th, td { border: 1px solid #ccc; padding: 3px 8px; text-align: left; }
caption { font-weight: bold; padding: 4px 0; }
img { max-width: 100%; margin: 4px 0; }
.row { display: flex; flex-wrap: wrap; gap: 8px; }
.replay { flex: 1 1 380px; min-width: 320px; }
.replay iframe { width: 100%; height: 380px; border: 1px solid #ccc; }
.replay p { margin: 2px 0; font-size: 13px; }
#coop-qp-controls { position: sticky; top: 0; background: #fff; padding: 6px 0;
  z-index: 2; border-bottom: 1px solid #ddd; }
#coop-qp-time { width: 60%; vertical-align: middle; }
"""


@dataclass(frozen=True)
class WorstTrial:
    """The worst trial of one strategy.

    Attributes:
        strategy: the strategy.
        trial: its index (from 0).
        seed: its seed.
        status: its stored status.
    """

    strategy: str
    trial: int
    seed: int
    status: str


def worst_trials(result: CampaignResult) -> list[WorstTrial]:
    """Each strategy's worst trial (module docstring); none for a strategy without trials."""
    rank = {s.value: k for k, s in enumerate(SEVERITY)}
    out = []
    for s in result.summaries:
        rows = result.records[s.strategy]
        if not rows:
            continue

        def badness(k: int, rows: list[dict[str, Any]] = rows) -> tuple[int, int, float]:
            """Smaller is worse: failed first, the most severe status first, then the peak."""
            status = str(rows[k].get("status"))
            peak = rows[k].get("peak_torque_ratio")
            peak = float(peak) if isinstance(peak, int | float) else float("inf")
            if status == RunStatus.OK.value:
                return (1, 0, -peak)
            return (0, rank.get(status, len(SEVERITY)), -peak)

        k = min(range(len(rows)), key=badness)
        out.append(WorstTrial(s.strategy, k, result.base_seed + k, str(rows[k].get("status"))))
    return out


def _png(fig: Any) -> str:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=90)
    return "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode("ascii")


def _replay(
    result: CampaignResult, strategy: str, trial: int, fps: float
) -> tuple[str, str, list[str]]:
    """The replay page of one trial run again ("" for an invalid trial), its caption and
    the names of its arms."""
    from coop_qp.visualization import render_html

    spec = result.specs[strategy][trial]
    stored = result.records[strategy][trial]
    e = html.escape
    if stored.get("status") == RunStatus.INVALID.value:
        detail = e(str(stored.get("status_detail")))
        return "", f"<b>{e(strategy)}</b>: invalid, no replay ({detail})", []
    rerun = spec.run()
    status = rerun.metrics.status
    caption = (
        f"<b>{e(strategy)}</b>: {e(status)}, peak |tau|/limit "
        f"{rerun.metrics.peak_torque_ratio:.3f}, pos max "
        f"{rerun.metrics.position_error_max_m * 1e3:.3g} mm"
    )
    if status != stored.get("status"):
        caption += f" (the store says {e(str(stored.get('status')))}: the rerun differs)"
    # The legend shows the run's status, the one the tables count, not the runner's.
    page = render_html(rerun.judged_log(), fps=fps, title=f"{strategy}, seed {spec.seed}")
    return page, caption, [a.name for a in rerun.log.arms]


def render_report(result: CampaignResult, fps: float = 30.0, replays: bool = True) -> str:
    """The report page of a campaign as a string (module docstring).

    Args:
        result: the campaign (with its ``specs``, as :func:`coop_qp.campaign` returns it).
        fps: frames per second of simulated time of the replays [1/s].
        replays: run the worst trials again and embed their replays.
    """
    from coop_qp.plotting import campaign_figures

    e = html.escape
    heads, rows = result._strategy_rows()
    pheads, prows = result._pair_rows()
    from coop_qp.display import html_table

    parts = [
        f"<h1>{e(result.task)}: campaign of {result.trials} paired trials per strategy</h1>",
        f"<p>Trial k of every strategy ran with the seed {result.base_seed} + k of the task's "
        "[perturbations]: every strategy met the same worlds. Success is status ok, with its "
        "Wilson 95 % interval; metrics are median / p90 / worst over the trials; a pair's "
        "p-value is the exact McNemar test on the trials only one of the two kept ok.</p>",
        html_table(heads, rows, "per strategy (metrics: median / p90 / worst)"),
        html_table(pheads, prows, "paired trials (same seed)"),
    ]
    for name, fig in campaign_figures(result).items():
        parts.append(f'<img alt="{e(name)}" src="{_png(fig)}">')
    t0 = 0.0
    if replays and result.specs:
        parts.append(
            '<h2>Worst trials, side by side on the same seed</h2><div id="coop-qp-controls">'
            '<button id="coop-qp-play">play</button> <input id="coop-qp-time" type="range" '
            'min="0" max="0" step="0.001" value="0"> <span id="coop-qp-time-label"></span>'
            "</div>"
        )
        done: set[int] = set()
        for worst in worst_trials(result):
            if worst.seed in done:
                continue
            done.add(worst.seed)
            sharing = [w.strategy for w in worst_trials(result) if w.seed == worst.seed]
            parts.append(
                f"<h3>seed {worst.seed} (trial {worst.trial}): the worst trial of "
                f"{e(', '.join(sharing))}</h3><div class='row'>"
            )
            for s in result.strategies:
                page, caption, arms = _replay(result, s.name, worst.trial, fps)
                frame = (
                    f'<iframe class="coop-qp-replay" data-arms="{e(json.dumps(arms))}" '
                    f'srcdoc="{html.escape(page, quote=True)}"></iframe>'
                    if page
                    else ""
                )
                parts.append(f"<div class='replay'><p>{caption}</p>{frame}</div>")
            parts.append("</div>")
    return (
        '<!DOCTYPE html>\n<html>\n<head>\n<meta charset="utf-8">\n'
        f"<title>coop_qp campaign: {e(result.task)}</title>\n<style>{_STYLE}</style>\n"
        f'</head>\n<body data-status="loading" data-t0="{t0:g}">\n'
        + "\n".join(parts)
        + f"\n<script>{_SCRIPT}</script>\n</body>\n</html>\n"
    )


def write_campaign_report(
    result: CampaignResult, path: str | Path, fps: float = 30.0, replays: bool = True
) -> Path:
    """Write the report page of :func:`render_report` to ``path`` atomically; the path."""
    path = Path(path)
    atomic_write_text(path, render_report(result, fps=fps, replays=replays))
    return path
