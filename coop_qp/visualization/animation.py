"""A run as a meshcat animation: the log decimated to a frame rate, one track per moving part.

The log has one sample per control tick (1 kHz); the animation has

    n_frames = 1 + floor((t[-1] - t[0]) * fps)

frames, frame k showing the tick nearest to ``t[0] + k / fps`` (a 2 s run at 30 fps has 61
frames). Placements and forces are those of that tick; the joint rings show the largest
torque ratio since the previous frame, so that a saturation shorter than a frame is not
lost by the decimation.

A node whose placement (or colour) is the same in every frame gets no track, only its
placement in the scene set-up: the fixed base links, for instance.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from coop_qp.exceptions import InputError
from coop_qp.simulation.log import RunLog
from coop_qp.visualization import threejs as js
from coop_qp.visualization.arrows import nice_force_scale
from coop_qp.visualization.contact_view import views_from_arrays
from coop_qp.visualization.meshcat_scene import SceneFrame, SceneStyle, TeamScene, ViewState

DEFAULT_FPS = 30.0
MAX_FRAMES = 1_000_000  # frames of one replay (9 h at 30 frames a second)


def frame_count(duration: float, fps: float) -> int:
    """Number of animation frames of a run lasting ``duration`` [s] at ``fps`` [1/s]."""
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive frame rate [1/s], got {fps!r}.")
    if not (math.isfinite(duration) and duration >= 0):
        raise ValueError(f"duration must be a non-negative time [s], got {duration!r}.")
    n = 1 + math.floor(duration * fps + 1e-9)
    if n > MAX_FRAMES:
        raise InputError(
            f"a replay of {duration:.3g} s at {fps:g} frames a second has {n:.3g} frames, more "
            f"than the {MAX_FRAMES:,} a page can hold; replay a shorter run."
        )
    return n


def frame_ticks(t: np.ndarray, fps: float) -> np.ndarray:
    """Log tick index shown by each frame: the tick nearest to ``t[0] + k / fps``."""
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size == 0 or np.any(np.diff(t) <= 0):
        raise ValueError("the log's times t must be a non-empty increasing (T,) array [s].")
    n = frame_count(float(t[-1] - t[0]), fps)
    wanted = t[0] + np.arange(n) / fps
    if t.size == 1:
        return np.zeros(n, dtype=int)
    right = np.clip(np.searchsorted(t, wanted), 1, t.size - 1)
    left = right - 1
    return np.where(np.abs(t[left] - wanted) <= np.abs(t[right] - wanted), left, right)


@dataclass(frozen=True)
class LogFrames:
    """A run's frames: which ticks they show and the state at each.

    Attributes:
        fps: frame rate [1/s] of simulated time.
        ticks: (n_frames,) log tick index of each frame.
        times: (n_frames,) simulated time of each frame [s].
        states: the team's state at each frame.
    """

    fps: float
    ticks: np.ndarray
    times: np.ndarray
    states: tuple[ViewState, ...]

    @property
    def count(self) -> int:
        """Number of frames."""
        return int(self.ticks.size)


def log_frames(log: RunLog, fps: float = DEFAULT_FPS) -> LogFrames:
    """Decimate a run to ``fps`` frames per second of simulated time (see module docstring)."""
    ticks = frame_ticks(log.t, fps)
    n_arms = len(log.arms)
    T = log.ticks
    for name, arr in (
        ("grasp_wrenches", log.grasp_wrenches),
        ("internal_wrenches", log.internal_wrenches),
    ):
        if arr.shape != (T, n_arms, 6):
            raise ValueError(f"log.{name} must be ({T}, {n_arms}, 6), got {arr.shape}.")
    if log.object_pose.shape != (T, 4, 4):
        raise ValueError(f"log.object_pose must be ({T}, 4, 4), got {log.object_pose.shape}.")
    has_desired = log.desired_pose is not None and log.desired_pose.shape == (T, 4, 4)
    ratios = [np.abs(tau) / arm.torque_limit for tau, arm in zip(log.tau, log.arms, strict=True)]
    ex = log.extra
    pads = all(
        k in ex
        for k in ("contact_frame", "contact_normal_force", "contact_margin", "contact_points")
    )
    push_force = ex.get("push_force_N")
    push_point = ex.get("push_point_m")
    states = []
    previous = -1
    for tick in ticks:
        window = slice(previous + 1, tick + 1) if tick > previous else slice(tick, tick + 1)
        states.append(
            ViewState(
                q=tuple(np.asarray(q[tick], dtype=float) for q in log.q),
                object_pose=np.asarray(log.object_pose[tick], dtype=float),
                forces=np.asarray(log.grasp_wrenches[tick, :, :3], dtype=float),
                internal_forces=np.asarray(log.internal_wrenches[tick, :, :3], dtype=float),
                torque_ratio=tuple(r[window].max(axis=0) for r in ratios),
                desired_pose=np.asarray(log.desired_pose[tick], dtype=float)
                if has_desired
                else None,
                contacts=views_from_arrays(
                    ex["contact_frame"][tick],
                    ex["contact_normal_force"][tick],
                    # the worst margin since the last frame: a brief red is not skipped
                    np.nanmin(ex["contact_margin"][window], axis=0),
                    ex["contact_points"][tick],
                )
                if pads
                else None,
                push=_push(push_force, push_point, window),
            )
        )
        previous = int(tick)
    return LogFrames(
        fps=float(fps), ticks=ticks, times=np.asarray(log.t)[ticks], states=tuple(states)
    )


def _push(
    force: np.ndarray | None, point: np.ndarray | None, window: slice
) -> tuple[np.ndarray, np.ndarray] | None:
    """The strongest push since the last frame (a push shorter than a frame is not lost),
    as (point [m], force [N]), world; None when none acts."""
    if force is None or point is None:
        return None
    f = np.nan_to_num(np.asarray(force[window], dtype=float))
    k = int(np.argmax(np.linalg.norm(f, axis=1)))
    p = np.asarray(point[window][k], dtype=float)
    if not np.all(np.isfinite(p)):
        return None
    return p, f[k]


def scene_for_log(log: RunLog, style: SceneStyle | None = None) -> TeamScene:
    """The scene of a logged team; with no style, forces are scaled to fit (1-2-5 N/m)."""
    if style is None:
        largest = max(
            float(np.max(np.linalg.norm(log.grasp_wrenches[..., :3], axis=-1), initial=0.0)),
            float(np.max(np.linalg.norm(log.internal_wrenches[..., :3], axis=-1), initial=0.0)),
        )
        style = SceneStyle(newtons_per_metre=nice_force_scale(largest))
    arms = log.robots()
    grasps = [np.asarray(a.grasp, dtype=float) for a in log.arms]
    mu = log.extra.get("contact_pyramid_friction")
    pyramids = None
    if mu is not None and mu.shape[0] and "contact_frame" in log.extra:
        pyramids = [float(v) if np.isfinite(v) else None for v in mu[0]]
    pushes = "push_force_N" in log.extra and "push_point_m" in log.extra
    return TeamScene(arms, log.object_size, grasps, style, pyramids, pushes=pushes)


def _decompose(matrices: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions (n, 3), quaternions (n, 4) xyzw (sign-continuous), axis scales (n, 3)."""
    position = matrices[:, :3, 3]
    scale = np.linalg.norm(matrices[:, :3, :3], axis=1)
    rotations = matrices[:, :3, :3] / scale[:, None, :]
    quats = np.array([pin.Quaternion(r).coeffs() for r in rotations])  # x, y, z, w
    for i in range(1, len(quats)):
        if quats[i] @ quats[i - 1] < 0:
            quats[i] = -quats[i]
    return position, quats, scale


def _varies(values: np.ndarray, atol: float = 1e-7) -> bool:
    return bool(np.any(np.abs(values - values[0]) > atol))


def animation_command(scene: TeamScene, frames: Sequence[SceneFrame], fps: float) -> js.Json:
    """The ``set_animation`` command playing ``frames`` at ``fps``, looping.

    Only the varying parts of the placements (position, rotation, scale) and colours get
    tracks; every track has one key per frame.
    """
    if not frames:
        raise ValueError("an animation needs at least one frame.")
    clips: list[tuple[str, list[js.Json]]] = []
    for path in frames[0].transforms:
        matrices = np.array([f.transforms[path] for f in frames])
        if not _varies(matrices):
            continue
        position, quaternion, scale = _decompose(matrices)
        tracks = []
        if _varies(position):
            tracks.append(js.track(".position", "vector3", position))
        if _varies(quaternion):
            tracks.append(js.track(".quaternion", "quaternion", quaternion))
        if _varies(scale):
            tracks.append(js.track(".scale", "vector3", scale))
        clips.append((path, tracks))
    for path in frames[0].colours:
        rgb = np.array([f.colours[path] for f in frames])
        if _varies(rgb, atol=0.5 / 255):
            clips.append((f"{path}/<object>", [js.track(".material.color", "color", rgb)]))
    if not clips:
        # Nothing moves: one still track keeps the frame count readable by the page.
        still = np.repeat(frames[0].transforms[scene.object_path][None, :3, 3], len(frames), 0)
        clips.append((scene.object_path, [js.track(".position", "vector3", still)]))
    return js.set_animation(clips, fps)


def log_commands(
    log: RunLog, fps: float = DEFAULT_FPS, style: SceneStyle | None = None
) -> tuple[TeamScene, LogFrames, list[js.Json]]:
    """The scene, the frames and every command (set-up, then animation) replaying ``log``."""
    scene = scene_for_log(log, style)
    frames = log_frames(log, fps)
    scene_frames = [scene.frame(s) for s in frames.states]
    cmds = scene.setup_commands(frames.states[0])
    cmds.append(animation_command(scene, scene_frames, fps))
    return scene, frames, cmds
