"""Meshcat views of a team: live while a run goes on, or a self-contained HTML replay.

Importing this package does not import meshcat; the viewers do, and raise
:class:`~coop_qp.exceptions.OptionalDependencyError` (``pip install meshcat``) without it.

* :class:`LiveViewer` streams a run to a meshcat page (pass it to the runner as an observer).
* :func:`write_html` / :func:`render_html` turn a :class:`~coop_qp.simulation.log.RunLog`
  into one HTML file with the whole run as an animation, no server and no network needed;
  :func:`replay_cell` shows that page in a notebook cell, and a :class:`LiveViewer` shows its
  live page in a cell (``viewer.jupyter_cell()``, or the viewer as a cell's last line).
* :class:`TeamScene` is the scene itself (meshcat commands), for scripts and notebooks;
  :func:`demo_log` is a synthetic run to try them on.

See docs/visualization.md for what the colours and arrows mean.
"""

from coop_qp.simulation.observer import RunObserver, feed_log
from coop_qp.visualization.animation import DEFAULT_FPS, frame_count, frame_ticks, log_frames
from coop_qp.visualization.arrows import ArrowShape, nice_force_scale
from coop_qp.visualization.colors import torque_ratio_colours
from coop_qp.visualization.demo import demo_log
from coop_qp.visualization.live import LiveViewer
from coop_qp.visualization.meshcat_scene import SceneFrame, SceneStyle, TeamScene, ViewState
from coop_qp.visualization.replay import ReplayCell, render_html, replay_cell, write_html

__all__ = [
    "DEFAULT_FPS",
    "ArrowShape",
    "LiveViewer",
    "ReplayCell",
    "RunObserver",
    "SceneFrame",
    "SceneStyle",
    "TeamScene",
    "ViewState",
    "demo_log",
    "feed_log",
    "frame_count",
    "frame_ticks",
    "log_frames",
    "nice_force_scale",
    "render_html",
    "replay_cell",
    "torque_ratio_colours",
    "write_html",
]
