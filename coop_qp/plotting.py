"""Plots of a closed-loop run: tracking error, internal force and, for the adaptive
controller, the parameter estimates against the truth.

``coop-qp run TASK --plot DIR`` writes the figures of :func:`run_figures`. Everything comes
from the :class:`~coop_qp.simulation.log.RunLog`: the object poses and weld wrenches measured
in MuJoCo, the commanded torques, and the controller's per-tick ``info`` series
(``theta_hat``, ``theta_true``, ``f_d`` for the adaptive controller).

The figures are :class:`matplotlib.figure.Figure` objects made without pyplot: no backend is
selected or switched and no figure is registered with pyplot, so a script or a notebook keeps
its own matplotlib settings, a notebook shows a returned figure in its cell, and nothing has
to be closed. Files are written only when a folder is given. Matplotlib is imported inside the
functions (an optional dependency), so importing this module costs nothing.
"""

from __future__ import annotations

import functools
import io
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from coop_qp.exceptions import OptionalDependencyError
from coop_qp.metrics import WINDOW, tracking_errors
from coop_qp.models.grasp import internal_magnitudes, paper_projector
from coop_qp.outputs import atomic_path
from coop_qp.simulation.log import RunLog

if TYPE_CHECKING:
    from matplotlib.figure import Figure

_AXIS_COLOURS = ("tab:red", "tab:green", "tab:blue")


def _as_log(result_or_log: Any) -> RunLog:
    """A RunLog as given, or a RunResult's log with the run's status (its title shows it)."""
    judged = getattr(result_or_log, "judged_log", None)
    log = judged() if callable(judged) else result_or_log
    if not isinstance(log, RunLog):
        raise TypeError(
            f"plot_run needs a RunLog or a RunResult, got {type(result_or_log).__name__}."
        )
    return log


def grasp_points(log: RunLog) -> np.ndarray:
    """(T, N, 3) hand frame origins [m], world: the object pose composed with each grasp."""
    R, p = log.object_pose[:, :3, :3], log.object_pose[:, :3, 3]
    return np.stack([p + R @ a.grasp[:3, 3] for a in log.arms], axis=1)


def squeeze_series(log: RunLog) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Two-arm runs, per tick: the squeeze [N] (internal force along the line between the
    grasps, positive when the hands push towards each other), the rest of the internal
    force (shear) and the internal moment, each RMS over the two hands [N], [N m].

    The internal wrench is the controller's own measurement (``info["internal_wrench"]``,
    its projector applied to the wrist wrenches) when the log has it, else the paper's
    ``P`` applied to the weld wrenches MuJoCo reports.
    """
    pts = grasp_points(log)
    logged = log.extra.get("internal_wrench")
    squeeze = np.full(log.ticks, np.nan)
    shear = np.full(log.ticks, np.nan)
    moment = np.full(log.ticks, np.nan)
    for k in range(log.ticks):
        p_1, p_2 = pts[k]
        if logged is not None:
            f = logged[k].reshape(2, 6)
        else:
            f = (paper_projector(p_1, p_2) @ log.grasp_wrenches[k].reshape(12)).reshape(2, 6)
        if not np.all(np.isfinite(f)):
            continue
        d = (p_2 - p_1) / np.linalg.norm(p_2 - p_1)
        squeeze[k] = 0.5 * (f[0, :3] - f[1, :3]) @ d
        e = f[:, :3] - np.outer([1.0, -1.0], squeeze[k] * d)
        shear[k] = float(np.sqrt(np.mean(np.sum(e**2, axis=1))))
        moment[k] = float(np.sqrt(np.mean(np.sum(f[:, 3:] ** 2, axis=1))))
    return squeeze, shear, moment


def estimates_series(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """From ``theta`` (T, 10): mass (T,) [kg], com (T, 3) [m], inertia about the com
    (T, 3, 3) [kg m^2], object frame (same algebra as :mod:`coop_qp.models.regressor`)."""
    m = theta[:, 0]
    c = theta[:, 1:4] / m[:, None]
    Ixx, Ixy, Iyy, Ixz, Iyz, Izz = theta[:, 4:].T
    I_o = np.stack(
        [
            np.stack([Ixx, Ixy, Ixz], -1),
            np.stack([Ixy, Iyy, Iyz], -1),
            np.stack([Ixz, Iyz, Izz], -1),
        ],
        axis=1,
    )
    cc = np.einsum("ti,tj->tij", c, c)
    # I_c = I_o + m [c x]^2 = I_o - m (|c|^2 I - c c^T)
    I_c = I_o - m[:, None, None] * (np.sum(c * c, axis=1)[:, None, None] * np.eye(3) - cc)
    return m, c, I_c


def _windows(ax: Any, t: np.ndarray) -> None:
    """Shade the first and last ``WINDOW`` seconds (when they do not overlap)."""
    if t.size and t[-1] - t[0] > 2 * WINDOW:
        ax.axvspan(t[0], t[0] + WINDOW, color="0.9", zorder=0)
        ax.axvspan(t[-1] - WINDOW, t[-1], color="0.9", zorder=0)


@functools.cache
def _figure_class() -> type[Figure]:
    """:class:`matplotlib.figure.Figure` with ``_repr_png_``: a notebook shows it as an image
    without pyplot's inline backend being set up (made once, matplotlib imported then)."""
    try:
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise OptionalDependencyError(
            "plots need matplotlib: pip install matplotlib (or the package's plots extra)"
        ) from exc

    class NotebookFigure(Figure):
        def _repr_png_(self) -> bytes:
            buffer = io.BytesIO()
            self.savefig(buffer, format="png", dpi=80)
            return buffer.getvalue()

    return NotebookFigure


def _figure(width: float, height: float) -> Figure:
    """A figure of ``width`` x ``height`` inches that pyplot does not know about."""
    return _figure_class()(figsize=(width, height))


def _written(figures: dict[str, Figure], directory: str | Path | None) -> list[Figure]:
    """``figures`` as a list, written as PNGs into ``directory`` first if one is given."""
    if directory is not None:
        write_figures(figures, directory)
    return list(figures.values())


def write_figures(figures: Mapping[str, Figure], directory: str | Path) -> list[Path]:
    """Write each figure as ``<directory>/<name>.png``, atomically; return the paths.

    Args:
        figures: the figures by file name (without ``.png``), as :func:`run_figures`,
            :func:`compare_figures` and :func:`stress_figures` return them.
        directory: where to write (created if needed).
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fig in figures.items():
        path = directory / f"{_file_name(name)}.png"
        _save(fig, path)
        paths.append(path)
    return paths


def plot_run(
    result_or_log: Any, directory: str | Path | None = None, name: str | None = None
) -> list[Figure]:
    """The summary figure of a run (a list of one), written as PNG into ``directory`` if given.

    See :func:`run_figures` for the panels; in a notebook, ``plot_run(result)[0]`` shows it.

    Args:
        result_or_log: a :class:`~coop_qp.api.RunResult` or a
            :class:`~coop_qp.simulation.log.RunLog`.
        directory: where to write ``<name>.png`` (created if needed); None writes nothing.
        name: the file's name without ``.png`` (default: task, controller and allocator).
    """
    return _written(run_figures(result_or_log, name), directory)


def run_figures(result_or_log: Any, name: str | None = None) -> dict[str, Figure]:
    """The summary figure of a run, by file name (default: task, controller and allocator).

    Panels: the object's tracking error (position [mm], orientation [mrad], log scale,
    RMS over the first and last 2 s shaded); the internal force measured from MuJoCo's
    welds against the desired squeeze ``f_d``; then, for the adaptive controller, the
    estimated mass, centre of mass and inertia against the truth (dashed); for other
    controllers, each arm's largest ``|tau| / limit``.

    Args:
        result_or_log: a :class:`~coop_qp.api.RunResult` or a
            :class:`~coop_qp.simulation.log.RunLog`.
        name: the file's name without ``.png``.
    """
    log = _as_log(result_or_log)
    theta = log.extra.get("theta_hat")
    adaptive = theta is not None and theta.ndim == 2 and theta.shape[1] == 10
    n_panels = 5 if adaptive else 3
    fig = _figure(10, 2.3 * n_panels + 0.8)
    axes = fig.subplots(n_panels, 1, sharex=True)
    title = f"{log.task}: controller {log.controller}"
    if log.allocator:
        title += f", allocator {log.allocator}"
    if log.status != "ok":
        title += f" -- {log.status}"
    fig.suptitle(title, fontsize=12)
    _tracking_panel(axes[0], log)
    _internal_panel(axes[1], log)
    if adaptive:
        assert theta is not None
        _estimate_panels(axes[2:], log, theta)
    else:
        _torque_panel(axes[2], log)
    axes[-1].set_xlabel("time [s]")
    if log.t.size > 1:
        axes[-1].set_xlim(log.t[0], log.t[-1])
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    if name is None:
        name = f"{log.task or 'run'}_{log.controller}" + (
            f"_{log.allocator}" if log.allocator else ""
        )
    return {_file_name(name): fig}


def _tracking_panel(ax: Any, log: RunLog) -> None:
    """The object frame's error (MuJoCo) against the desired one, log scale, with the RMS
    over the first and last :data:`WINDOW` seconds."""
    t = log.t
    pos, rot = tracking_errors(log)
    positive = np.concatenate([pos[pos > 0], rot[rot > 0]]) * 1e3
    floor = max(1e-4, 0.3 * float(np.percentile(positive, 5))) if positive.size else 1e-4
    ax.semilogy(t, np.maximum(pos * 1e3, floor), color="tab:blue", lw=1, label="position [mm]")
    ax.semilogy(
        t, np.maximum(rot * 1e3, floor), color="tab:orange", lw=1, label="orientation [mrad]"
    )
    _windows(ax, t)
    if t.size:
        first = pos[t < t[0] + WINDOW]
        last = pos[t > t[-1] - WINDOW]
        rms_first = float(np.sqrt(np.mean(first**2))) * 1e3
        rms_last = float(np.sqrt(np.mean(last**2))) * 1e3
        ax.text(0.01, 0.04, f"RMS first {WINDOW:.0f} s: {rms_first:.3g} mm", transform=ax.transAxes)
        ax.text(
            0.99,
            0.04,
            f"RMS last {WINDOW:.0f} s: {rms_last:.3g} mm",
            transform=ax.transAxes,
            ha="right",
        )
    ax.set_ylim(bottom=floor)
    ax.set_ylabel("object error")
    ax.set_title("Object tracking error (grey: the first and last 2 s)", fontsize=10, loc="left")
    ax.legend(loc="upper right", fontsize=8)


def _internal_panel(ax: Any, log: RunLog) -> None:
    """The internal wrench measured at the welds: squeeze, shear and moment for two arms
    (against ``f_d`` when the controller logged one), the internal force for more."""
    t = log.t
    if len(log.arms) == 2 and log.ticks:
        squeeze, shear, moment = squeeze_series(log)
        ax.plot(t, squeeze, color="tab:blue", lw=1, label="squeeze along the grasp line [N]")
        if "f_d" in log.extra:
            ax.plot(t, log.extra["f_d"][:, 0], "k--", lw=1, label="desired squeeze $f_d$ [N]")
        ax.plot(t, shear, color="tab:red", lw=0.8, label="other internal force, RMS [N]")
        ax.plot(t, moment, color="tab:purple", lw=0.8, label="internal moment, RMS [N m]")
        source = "controller's projector on the wrist (weld) wrenches"
        if "internal_wrench" not in log.extra:
            source = "paper's projector $P$ on MuJoCo's weld wrenches"
        ax.set_title(f"Internal wrench ({source})", fontsize=10, loc="left")
    else:
        f = np.array([internal_magnitudes(w)[0] for w in log.internal_wrenches])
        ax.plot(t, f, color="tab:blue", lw=1, label="internal force RMS over grasps")
        ax.set_title(
            "Internal force (non-squeezing split of the weld wrenches)", fontsize=10, loc="left"
        )
    ax.set_ylabel("[N], [N m]")
    ax.legend(loc="center right", fontsize=8)


def _estimate_panels(axes: Any, log: RunLog, theta: np.ndarray) -> None:
    """Three panels: the adaptive controller's mass, centre of mass and inertia estimates
    against the object the simulator moved (dashed)."""
    t = log.t
    m, c, I_c = estimates_series(theta)
    truth = log.truth
    mt = ct = It = None
    if truth is not None:
        mt, ct, It = estimates_series(truth.as_vector()[None, :])
    ax = axes[0]
    ax.plot(t, m, color="tab:blue", lw=1.2, label="estimate")
    if mt is not None:
        ax.axhline(mt[0], color="k", ls="--", lw=1, label="truth")
        ax.axhspan(0.9 * mt[0], 1.1 * mt[0], color="tab:green", alpha=0.12, label="truth +-10 %")
    ax.set_ylabel("mass [kg]")
    ax.set_title("Estimated mass (starts at the belief)", fontsize=10, loc="left")
    ax.legend(loc="lower right", fontsize=8)
    ax = axes[1]
    for j, (name, col) in enumerate(zip("xyz", _AXIS_COLOURS, strict=True)):
        ax.plot(t, c[:, j] * 100, color=col, lw=1.2, label=f"$c_{name}$")
        if ct is not None:
            ax.axhline(ct[0, j] * 100, color=col, ls="--", lw=1)
    ax.set_ylabel("com [cm]")
    ax.set_title("Estimated centre of mass, object frame (dashed: truth)", fontsize=10, loc="left")
    ax.legend(loc="upper right", fontsize=8, ncol=3)
    ax = axes[2]
    for j, (name, col) in enumerate(zip(("xx", "yy", "zz"), _AXIS_COLOURS, strict=True)):
        ax.plot(t, I_c[:, j, j] * 1e3, color=col, lw=1.2, label=f"$I_{{{name}}}$")
        if It is not None:
            ax.axhline(It[0, j, j] * 1e3, color=col, ls="--", lw=1)
    for (a, b), name in (((0, 1), "xy"), ((0, 2), "xz"), ((1, 2), "yz")):
        label = f"$I_{{{name}}}$" if name == "xy" else None
        ax.plot(t, I_c[:, a, b] * 1e3, color="0.5", lw=0.7, label=label)
    ax.set_ylabel("[g m$^2$]")
    ax.set_title(
        "Estimated inertia about the com, object axes (dashed: truth; grey: products)",
        fontsize=10,
        loc="left",
    )
    ax.legend(loc="upper right", fontsize=8, ncol=4)


def _torque_panel(ax: Any, log: RunLog) -> None:
    """Each arm's largest commanded ``|tau_j| / limit_j`` per tick."""
    for rec, tau in zip(log.arms, log.tau, strict=True):
        ax.plot(log.t, np.max(np.abs(tau) / rec.torque_limit, axis=1), lw=1, label=rec.name)
    ax.axhline(1.0, color="k", ls="--", lw=1, label="limit")
    ax.set_ylabel("max |tau|/limit")
    ax.set_title("Largest joint torque ratio per arm (commanded)", fontsize=10, loc="left")
    ax.legend(loc="best", fontsize=8)


def _file_name(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in text)


def _save(fig: Any, path: Path) -> None:
    """Save through a temporary file beside ``path`` (:func:`coop_qp.outputs.atomic_path`)."""

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")


def internal_force_series(log: RunLog) -> np.ndarray:
    """(T,) internal force [N] per tick: RMS over the grasps of the force part of the
    null-space (non-squeezing) split of MuJoCo's weld wrenches, as in the metrics."""
    return np.sqrt(np.mean(np.sum(log.internal_wrenches[:, :, :3] ** 2, axis=2), axis=1))


def plot_compare(result: Any, directory: str | Path | None = None) -> list[Figure]:
    """The figures of :func:`compare_figures`, written as PNGs into ``directory`` if given.

    Args:
        result: a :class:`~coop_qp.studies.compare.CompareResult`.
        directory: where to write (created if needed); None writes nothing.
    """
    return _written(compare_figures(result), directory)


def compare_figures(result: Any) -> dict[str, Figure]:
    """The figures of ``coop-qp compare --plot`` by file name: one line per strategy.

    ``<task>_compare_torque.png``: per arm, the commanded ``|tau_j| / limit_j`` of its most
    loaded joint at each tick (1 = the limit); ``<task>_compare_internal_force.png``: the
    internal force measured in MuJoCo's welds; ``<task>_compare_tracking.png``: position and
    orientation error of the object; ``<task>_compare_shares.png``: the load share
    ``alpha_i(t)`` of each arm, for the strategies that have shares; and one
    :func:`plot_run` figure per strategy, ``<task>_<strategy>.png``.

    Args:
        result: a :class:`~coop_qp.studies.compare.CompareResult`.
    """
    logs = {name: r.log for name, r in result.results.items() if r.log.ticks}
    if not logs:
        return {}
    task = _file_name(result.task)
    colours = {name: f"C{k % 10}" for k, name in enumerate(logs)}
    arm_names = [a.name for a in next(iter(logs.values())).arms]
    figures: dict[str, Figure] = {}

    def finish(fig: Any, axes: Any, title: str, file: str) -> None:
        fig.suptitle(f"{result.task}: {title}", fontsize=12)
        for ax in np.atleast_1d(axes):
            ax.grid(True, alpha=0.3)
        np.atleast_1d(axes)[-1].set_xlabel("time [s]")
        fig.tight_layout()
        figures[f"{task}_compare_{file}"] = fig

    fig = _figure(10, 2.4 * len(arm_names) + 0.8)
    axes = fig.subplots(len(arm_names), 1, sharex=True)
    for ax, (i, arm) in zip(np.atleast_1d(axes), enumerate(arm_names), strict=True):
        for name, log in logs.items():
            ratio = np.abs(log.tau[i]) / log.arms[i].torque_limit
            ax.plot(log.t, np.max(ratio, axis=1), lw=1, color=colours[name], label=name)
        ax.axhline(1.0, color="k", ls="--", lw=1, label="torque limit")
        ax.set_ylabel("|tau| / limit")
        ax.set_title(
            f"arm {arm}: its most loaded joint at each tick (commanded)", fontsize=10, loc="left"
        )
        ax.legend(loc="upper left", fontsize=8, ncol=3)
    finish(fig, axes, "torque ratio of the most loaded joint, per arm", "torque")

    fig = _figure(10, 3.4)
    ax = fig.subplots(1, 1)
    for name, log in logs.items():
        ax.plot(log.t, internal_force_series(log), lw=1, color=colours[name], label=name)
    ax.set_ylabel("internal force [N]")
    ax.set_title(
        "measured in MuJoCo's welds (null-space part of the grasp forces, RMS over arms)",
        fontsize=10,
        loc="left",
    )
    ax.legend(loc="upper left", fontsize=8, ncol=3)
    finish(fig, ax, "internal (squeezing) force", "internal_force")

    fig = _figure(10, 5.6)
    axes = fig.subplots(2, 1, sharex=True)
    for name, log in logs.items():
        pos, rot = tracking_errors(log)
        axes[0].plot(log.t, pos * 1e3, lw=1, color=colours[name], label=name)
        axes[1].plot(log.t, rot * 1e3, lw=1, color=colours[name], label=name)
    axes[0].set_ylabel("position [mm]")
    axes[1].set_ylabel("orientation [mrad]")
    axes[0].set_title("object position error |p_desired - p| (MuJoCo)", fontsize=10, loc="left")
    axes[1].set_title("object orientation error |log(R_desired R^T)|", fontsize=10, loc="left")
    axes[0].legend(loc="upper left", fontsize=8, ncol=3)
    finish(fig, axes, "tracking error of the object", "tracking")

    shared = {n: log for n, log in logs.items() if "alpha" in log.extra}
    if shared:
        fig = _figure(10, 2.2 * len(arm_names) + 0.8)
        axes = fig.subplots(len(arm_names), 1, sharex=True)
        for ax, (i, arm) in zip(np.atleast_1d(axes), enumerate(arm_names), strict=True):
            for name, log in shared.items():
                ax.plot(log.t, log.extra["alpha"][:, i], lw=1, color=colours[name], label=name)
            ax.set_ylabel(f"alpha ({arm})")
            ax.set_title(
                f"share of the object wrench carried by arm {arm}", fontsize=10, loc="left"
            )
            ax.legend(loc="upper left", fontsize=8, ncol=3)
        finish(fig, axes, "load shares alpha_i(t)", "shares")

    for name, r in result.results.items():
        figures.update(run_figures(r, name=f"{result.task}_{name}"))
    return figures


def plot_stress(result: Any, directory: str | Path | None = None) -> list[Figure]:
    """The figure of :func:`stress_figures` (a list of one), written into ``directory`` if
    given.

    Args:
        result: a :class:`~coop_qp.studies.stress.StressResult`.
        directory: where to write (created if needed); None writes nothing.
    """
    return _written(stress_figures(result), directory)


def stress_figures(result: Any) -> dict[str, Figure]:
    """The figure of ``coop-qp stress --plot``, named ``<task>_stress_<field>``.

    Against the varied value, one line per strategy: the run's peak commanded ``|tau|/limit``
    and its largest object position and orientation errors, with the thresholds of the run
    status (dashed) and each strategy's limit (a dotted vertical line in its colour). With
    ``stress --trials``, each point is the median over the trials at that value.

    Args:
        result: a :class:`~coop_qp.studies.stress.StressResult`.
    """
    fig = _figure(10, 8.4)
    axes = fig.subplots(3, 1, sharex=True)
    limits = result.status_limits
    for k, name in enumerate(result.limits):
        colour = f"C{k % 10}"
        rows = _median_per_value(
            [r for r in result.runs if r.get("strategy") == name and "peak_torque_ratio" in r]
        )
        v = np.array([r["sweep_value"] for r in rows])
        axes[0].plot(
            v, [r["peak_torque_ratio"] for r in rows], "o-", ms=3, lw=1, color=colour, label=name
        )
        axes[1].plot(
            v, [r["position_error_max_m"] * 1e3 for r in rows], "o-", ms=3, lw=1, color=colour
        )
        axes[2].plot(
            v, [r["orientation_error_max_rad"] for r in rows], "o-", ms=3, lw=1, color=colour
        )
        if result.limits[name] is not None:
            for ax in axes:
                ax.axvline(result.limits[name], color=colour, ls=":", lw=1.5)
    axes[0].axhline(limits.torque_ratio_max, color="k", ls="--", lw=1, label="saturation")
    axes[1].axhline(
        limits.position_error_max * 1e3, color="k", ls="--", lw=1, label="tracking lost"
    )
    axes[2].axhline(limits.orientation_error_max, color="k", ls="--", lw=1)
    axes[0].set_ylabel("peak |tau| / limit")
    axes[1].set_ylabel("max position\nerror [mm]")
    axes[2].set_ylabel("max orientation\nerror [rad]")
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    for ax in axes:
        ax.set_yscale("log")
    axes[0].yaxis.set_major_formatter(ScalarFormatter())
    axes[0].yaxis.set_minor_formatter(NullFormatter())  # labelled minor ticks overlap
    axes[0].set_title(
        "largest commanded torque ratio of the run (any arm, any joint)", fontsize=10, loc="left"
    )
    axes[1].set_title("largest object position error of the run", fontsize=10, loc="left")
    axes[2].set_title("largest object orientation error of the run", fontsize=10, loc="left")
    axes[0].legend(loc="upper left", fontsize=8, ncol=3)
    axes[1].legend(loc="upper left", fontsize=8)
    axes[-1].set_xlabel(f"{result.field} (dotted: each strategy's limit)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"{result.task}: stress along {result.field}", fontsize=12)
    fig.tight_layout()
    return {f"{_file_name(result.task)}_stress_{_file_name(result.field)}": fig}


def _median_per_value(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per ``sweep_value`` (sorted), each metric the median over its runs (the
    trials of ``stress --trials``; a single run is itself)."""
    keys = ("peak_torque_ratio", "position_error_max_m", "orientation_error_max_rad")
    by_value: dict[float, list[dict[str, Any]]] = {}
    for r in rows:
        by_value.setdefault(r["sweep_value"], []).append(r)
    return [
        {
            "sweep_value": v,
            **{k: _nan_median([r.get(k) for r in by_value[v]]) for k in keys},
        }
        for v in sorted(by_value)
    ]


def _nan_median(values: list[Any]) -> float:
    """The median of the numbers (None and NaN left out); NaN when there is none."""
    x = np.array([v for v in values if _is_number(v)], dtype=float)
    return float(np.median(x)) if x.size else float("nan")


def plot_campaign(result: Any, directory: str | Path | None = None) -> list[Figure]:
    """The figures of :func:`campaign_figures`, written as PNGs into ``directory`` if given.

    Args:
        result: a :class:`~coop_qp.studies.campaign.CampaignResult`.
        directory: where to write (created if needed); None writes nothing.
    """
    return _written(campaign_figures(result), directory)


def _ecdf(ax: Any, values: list[float], colour: str, label: str) -> None:
    """The empirical CDF of ``values``: the fraction of trials at or below each value."""
    x = np.sort(np.asarray(values, dtype=float))
    x = x[np.isfinite(x)]
    if not x.size:
        return
    y = np.arange(1, x.size + 1) / x.size
    ax.step(np.r_[x[0], x], np.r_[0.0, y], where="post", color=colour, lw=1.5, label=label)


def campaign_figures(result: Any) -> dict[str, Figure]:
    """The figures of ``coop-qp campaign --plot`` by file name.

    ``<task>_campaign_success.png``: each strategy's success rate (status ``ok``) with its
    Wilson 95 % interval; ``<task>_campaign_ecdf.png``: the empirical CDFs over the trials of
    the peak commanded ``|tau|/limit`` and of the largest object position error (a curve to
    the left is better; the height at a value is the fraction of trials at or below it);
    ``<task>_campaign_wins.png``: for every two strategies, the paired trials (same seed) in
    which the row's strategy stayed ok and the column's did not.

    Args:
        result: a :class:`~coop_qp.studies.campaign.CampaignResult`.
    """
    task = _file_name(result.task)
    names = [s.strategy for s in result.summaries]
    colours = {name: f"C{k % 10}" for k, name in enumerate(names)}
    figures: dict[str, Figure] = {}
    title = f"{result.task}: {result.trials} paired trials per strategy"

    fig = _figure(max(5.0, 1.2 * len(names) + 2.5), 4.0)
    ax = fig.subplots(1, 1)
    k = np.arange(len(names))
    rate = np.array([s.success_rate for s in result.summaries])
    low = np.array([s.interval.low for s in result.summaries])
    high = np.array([s.interval.high for s in result.summaries])
    ax.bar(k, rate, color=[colours[n] for n in names], alpha=0.6)
    ax.errorbar(k, rate, yerr=[rate - low, high - rate], fmt="none", ecolor="k", capsize=6)
    for x, s in zip(k, result.summaries, strict=True):
        ax.text(float(x), 1.02, f"{s.successes}/{s.trials}", ha="center", fontsize=9)
    ax.set_xticks(k, names, rotation=20 if len(names) > 4 else 0)
    ax.set_ylim(0.0, 1.1)
    ax.set_ylabel("success rate (status ok)")
    ax.set_title("bars: rate; whiskers: Wilson 95 % interval", fontsize=10, loc="left")
    ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle(title, fontsize=12)
    fig.tight_layout()
    figures[f"{task}_campaign_success"] = fig

    fig = _figure(10, 4.0)
    axes = fig.subplots(1, 2)
    for name in names:
        rows = result.records[name]
        peak = [r["peak_torque_ratio"] for r in rows if _is_number(r.get("peak_torque_ratio"))]
        pos = [
            r["position_error_max_m"] * 1e3
            for r in rows
            if _is_number(r.get("position_error_max_m"))
        ]
        _ecdf(axes[0], peak, colours[name], name)
        _ecdf(axes[1], pos, colours[name], name)
    from matplotlib.ticker import MaxNLocator

    axes[0].xaxis.set_major_locator(MaxNLocator(6))
    axes[0].set_xlabel("peak commanded |tau| / limit of the run")
    axes[1].set_xlabel("largest object position error of the run [mm]")
    for ax in axes:
        ax.set_ylabel("fraction of trials")
        ax.set_ylim(0.0, 1.02)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="lower right", fontsize=8)
    fig.suptitle(f"{title}: distributions (left is better)", fontsize=12)
    fig.tight_layout()
    figures[f"{task}_campaign_ecdf"] = fig

    if len(names) > 1:
        wins = np.zeros((len(names), len(names)), dtype=int)
        index = {n: i for i, n in enumerate(names)}
        for p in result.pairs:
            wins[index[p.a], index[p.b]] = p.only_a
            wins[index[p.b], index[p.a]] = p.only_b
        fig = _figure(max(4.5, 0.9 * len(names) + 3.0), max(3.5, 0.8 * len(names) + 2.0))
        ax = fig.subplots(1, 1)
        image = ax.imshow(wins, cmap="Greens", vmin=0, vmax=max(1, int(wins.max())))
        for i in range(len(names)):
            for j in range(len(names)):
                text = "" if i == j else str(wins[i, j])
                ax.text(j, i, text, ha="center", va="center", fontsize=10)
        ax.set_xticks(range(len(names)), names, rotation=30, ha="right")
        ax.set_yticks(range(len(names)), names)
        ax.set_xlabel("... and this one failed")
        ax.set_ylabel("trials this one kept ok ...")
        fig.colorbar(image, ax=ax, label="paired trials won alone")
        fig.suptitle(f"{result.task}: paired wins (same seed)", fontsize=12)
        fig.tight_layout()
        figures[f"{task}_campaign_wins"] = fig
    return figures


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and np.isfinite(x)
