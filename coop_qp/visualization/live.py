"""The live viewer: streams a run to a meshcat page while it runs.

:class:`LiveViewer` is a :class:`~coop_qp.simulation.observer.RunObserver`. It starts
(or uses) a meshcat server on localhost and prints the page's URL. Updates are rate
limited (30 per second of wall time by default) and the run can be paced to real time or
slower; both happen in ``on_tick``, outside the controller call the runner times. Between
two updates ``on_tick`` only keeps the running peak of each joint's torque ratio (a few
microseconds), so that the rings show saturations shorter than an update period.

Everything sent is a meshcat command built by
:class:`~coop_qp.visualization.meshcat_scene.TeamScene`;
typed arrays go as the msgpack extension types the meshcat viewer decodes.
"""

from __future__ import annotations

import math
import time
import webbrowser
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from coop_qp.arms.robot import Robot
from coop_qp.exceptions import ViewerError
from coop_qp.simulation.log import RunLog
from coop_qp.visualization import threejs as js
from coop_qp.visualization._meshcat import require_meshcat
from coop_qp.visualization.animation import DEFAULT_FPS, log_commands
from coop_qp.visualization.contact_view import ContactView, views_from_arrays
from coop_qp.visualization.meshcat_scene import SceneFrame, SceneStyle, TeamScene, ViewState


class _Command:
    """A ready command in the shape ``meshcat.visualizer.ViewerWindow.send`` expects."""

    __slots__ = ("data",)

    def __init__(self, data: dict[str, Any]) -> None:
        self.data = data

    def lower(self) -> dict[str, Any]:
        return self.data


def _msgpack_ready(x: Any, ext: Callable[[int, bytes], Any]) -> Any:
    if isinstance(x, np.ndarray):
        return ext(js.TYPED_ARRAYS[x.dtype][1], x.tobytes())
    if isinstance(x, dict):
        return {k: _msgpack_ready(v, ext) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_msgpack_ready(v, ext) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    return x


class LiveViewer:
    """Streams a run to a meshcat page; implements the runner's observer protocol.

    Args:
        visualizer: a ``meshcat.Visualizer`` to draw into; by default one is started (a
            meshcat server on localhost) and its URL printed.
        max_rate: at most this many scene updates per second of wall time [1/s].
        realtime_factor: pace the run to this multiple of real time (1.0 real time, 0.5
            half speed); None lets it run as fast as it can. A run slower than that is
            never sped up.
        style: drawing options (the force scale of a live run is fixed: 100 N/m unless set).
        open_browser: also open the page in the default web browser.
        clock: wall clock [s] (for tests); sleep: how to wait [s] (for tests).
    """

    def __init__(
        self,
        visualizer: Any = None,
        *,
        max_rate: float = 30.0,
        realtime_factor: float | None = 1.0,
        style: SceneStyle | None = None,
        open_browser: bool = False,
        clock: Callable[[], float] = time.perf_counter,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        if not (math.isfinite(max_rate) and max_rate > 0):
            raise ValueError(f"max_rate must be a positive rate [1/s], got {max_rate!r}.")
        if realtime_factor is not None and not (
            math.isfinite(realtime_factor) and realtime_factor > 0
        ):
            raise ValueError(
                f"realtime_factor must be positive or None (no pacing), got {realtime_factor!r}."
            )
        meshcat = require_meshcat("the live viewer")
        import umsgpack  # installed with meshcat

        self._ext = umsgpack.Ext
        if visualizer is None:
            try:
                visualizer = meshcat.Visualizer()
            except Exception as exc:  # meshcat raises bare Exception when no port is free
                raise ViewerError(
                    f"the Meshcat server did not start ({exc}); free a port in 7000-7099 "
                    f"(or 6000-6099 for its ZMQ socket), or run without --view."
                ) from exc
        self.visualizer = visualizer
        self.max_rate = float(max_rate)
        self.realtime_factor = realtime_factor
        self.style = style or SceneStyle()
        self._clock = clock
        self._sleep = sleep
        self.scene: TeamScene | None = None
        self.updates = 0  # scene updates sent, set-up excluded
        self.status: str | None = None
        self._reset()
        if open_browser:
            webbrowser.open(self.url, new=2)

    def _reset(self) -> None:
        self._previous: SceneFrame | None = None
        self._contacts: tuple[ContactView | None, ...] | None = None
        self._push: tuple[np.ndarray, np.ndarray] | None = None
        self._pending: tuple[list[np.ndarray], np.ndarray, np.ndarray, np.ndarray] | None = None
        self._peak: list[np.ndarray] = []
        self._start: tuple[float, float] | None = None  # (t0 [s], wall0 [s])
        self._last_sent = -math.inf

    @property
    def url(self) -> str:
        """The page to open in a browser."""
        return str(self.visualizer.url())

    def jupyter_cell(self, height: int = 400) -> Any:
        """The live page in a notebook cell (meshcat's ``Visualizer.jupyter_cell``).

        An ``IPython.display.HTML`` iframe of the page on this machine's meshcat server: the
        cell follows the run while it goes on, and the page keeps the last scene (or the
        animation of :meth:`play`). Make it the last expression of a cell, or ``display`` it.
        Showing the viewer object itself does the same.

        Args:
            height: the cell's height [px].
        """
        return self.visualizer.jupyter_cell(height=height)

    def _repr_html_(self) -> str:
        return f'<div class="coop-qp-live">{self.jupyter_cell().data}</div>'

    def send(self, commands: Sequence[dict[str, Any]]) -> None:
        """Send meshcat commands (plain dicts, see :mod:`coop_qp.visualization.threejs`)."""
        window = self.visualizer.window
        for cmd in commands:
            window.send(_Command(_msgpack_ready(cmd, self._ext)))

    # --- RunObserver -----------------------------------------------------------------------

    def on_start(
        self, arms: Sequence[Robot], object_size: np.ndarray, grasps: Sequence[pin.SE3]
    ) -> None:
        """Build the scene; it is sent with the first tick, which gives the object's pose."""
        self.scene = TeamScene(arms, object_size, grasps, self.style)
        self.status = None
        self.updates = 0
        self._reset()
        self._peak = [np.zeros(r.nv) for r in arms]

    def on_tick(
        self,
        t: float,
        q: Sequence[np.ndarray],
        object_pose: pin.SE3,
        grasp_wrenches: np.ndarray,
        internal_wrenches: np.ndarray,
        tau: Sequence[np.ndarray],
        tau_limit: Sequence[np.ndarray],
    ) -> None:
        """Keep the torque peaks; pace to real time; update the page at most ``max_rate``/s."""
        if self.scene is None:
            raise RuntimeError("LiveViewer.on_tick before on_start.")
        for peak, tq, lim in zip(self._peak, tau, tau_limit, strict=True):
            np.maximum(peak, np.abs(tq) / lim, out=peak)
        now = self._clock()
        if self._start is None:
            state = self._state(q, object_pose, grasp_wrenches, internal_wrenches)
            self.send(self.scene.setup_commands(state))
            self._previous = self.scene.frame(state)
            now = self._clock()
            self._start = (float(t), now)
            self._last_sent = now
            return
        t0, wall0 = self._start
        if self.realtime_factor is not None:
            ahead = (float(t) - t0) / self.realtime_factor - (now - wall0)
            if ahead > 2e-3:
                self._sleep(ahead)
                now = self._clock()
        if now - self._last_sent >= 1.0 / self.max_rate:
            self.show(self._state(q, object_pose, grasp_wrenches, internal_wrenches))
            self._last_sent = now
            self._pending = None
        else:
            # Copies, in case the runner reuses its buffers; drawn by on_end if it is the last.
            self._pending = (
                [np.array(x, dtype=float) for x in q],
                object_pose.homogeneous,
                np.array(grasp_wrenches, dtype=float),
                np.array(internal_wrenches, dtype=float),
            )

    def on_contacts(
        self,
        pyramid_friction: np.ndarray,
        frames: np.ndarray,
        normal_forces: np.ndarray,
        margins: np.ndarray,
        points: np.ndarray,
    ) -> None:
        """The pads' contacts of the coming tick (friction grasps; see RunObserver)."""
        if self.scene is not None and self._start is None:
            self.scene.pyramid_friction = [
                float(v) if np.isfinite(v) else None for v in pyramid_friction
            ]
        self._contacts = views_from_arrays(frames, normal_forces, margins, points)

    def on_push(self, point: np.ndarray, force: np.ndarray) -> None:
        """The push on the object at the coming tick: ``point`` (3,) [m] world (NaN: none
        acts), ``force`` (3,) [N] world axes (runs with ``[perturbations]`` pushes)."""
        if self.scene is not None and self._start is None:
            self.scene.show_push = True
        p = np.asarray(point, dtype=float)
        self._push = (p.copy(), np.array(force, dtype=float)) if np.all(np.isfinite(p)) else None

    def on_end(self, status: str) -> None:
        """Show the last tick (if not shown yet) and remember the run's status."""
        self.status = status
        if self._pending is not None and self.scene is not None:
            self.show(self._state(*self._pending))
            self._pending = None

    # --- helpers ----------------------------------------------------------------------------

    def _state(
        self,
        q: Sequence[np.ndarray],
        object_pose: pin.SE3 | np.ndarray,
        grasp_wrenches: np.ndarray,
        internal_wrenches: np.ndarray,
    ) -> ViewState:
        """The state to draw, with the torque peaks since the last update (then reset)."""
        pose = object_pose.homogeneous if isinstance(object_pose, pin.SE3) else object_pose
        state = ViewState(
            q=tuple(np.array(x, dtype=float) for x in q),
            object_pose=np.array(pose, dtype=float),
            forces=np.array(np.asarray(grasp_wrenches)[:, :3], dtype=float),
            internal_forces=np.array(np.asarray(internal_wrenches)[:, :3], dtype=float),
            torque_ratio=tuple(p.copy() for p in self._peak),
            contacts=self._contacts,
            push=self._push,
        )
        for p in self._peak:
            p[:] = 0.0
        return state

    def show(self, state: ViewState) -> None:
        """Draw one state now (sending only what changed since the last one)."""
        if self.scene is None:
            raise RuntimeError("LiveViewer.show before on_start (or play).")
        frame = self.scene.frame(state)
        self.send(self.scene.frame_commands(frame, self._previous))
        self._previous = frame
        self.updates += 1

    def play(self, log: RunLog, fps: float = DEFAULT_FPS, style: SceneStyle | None = None) -> None:
        """Replace the page's scene with ``log`` as an animation (the page's Animations menu)."""
        scene, _, commands = log_commands(log, fps, style)
        self.scene = scene
        self.send(commands)
        self._previous = None
