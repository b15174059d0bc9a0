"""Time one control tick of every controller and allocator, for 2, 4 and 8 Pandas.

    python benchmarks/bench_tick.py [--json PATH] [--ticks 2000] [--arms 2,4,8]

For each team (two Pandas: the ``heavy_two_panda`` task, and its pads variant
``heavy_two_panda_pads`` for the ``qp (pads)`` row; 4 and 8 Pandas along a longer box,
generated here by :func:`ring_task`), the joint states of a real closed-loop run are recorded first; every
controller then replays ``--ticks`` of them after a warm-up, all in this one process, so
ratios are taken within one run. Per row:

* ``median_us``, ``p99_us``: the tick (``controller.compute``) as the runner calls it;
* ``floor_us``: the median of what no Python implementation can avoid: the Pinocchio calls
  of all arms, plus (QP controller) the solver's own ``solve`` call, timed inside the tick;
* ``naive_median_us`` (QP controller): the straightforward implementation, the same QP
  rebuilt with numpy (the reference builder) and ``qpsolvers.solve_qp`` each tick;
* ``realtime_factor``: simulated time / wall time of a closed-loop MuJoCo run with the
  project's runner (its logging and checks included), controller with its defaults; the
  median of 3 runs after a warm-up run.

Every row's ticks are measured in 10 interleaved rounds (and the closed-loop runs in
interleaved rounds too), so that load from elsewhere on the machine falls on every row
alike and the ratios within one run stay fair.

``path`` says which implementation the row asks for: ``fast`` (the controller's compiled
path) or ``reference`` (the readable code, for the ratio). A ``fast`` row whose controller
declined its compiled path (``fast_path`` None, or ticks computed by the reference code:
``reference_ticks``) is still measured, marked ``declined`` with the reason, and the script
exits with status 1 after the table, naming every such row. Not a test: numbers depend on
the machine; run it on a quiet one.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from coop_qp.api import make_scene
from coop_qp.controllers.qp import QPController
from coop_qp.models.team import TeamState
from coop_qp.qp.cooperative.formulation import build_problem, decode
from coop_qp.qp.daqp_solver import DaqpSolver
from coop_qp.qp.solver import BACKEND_SETTINGS, Backend, ProxQPSolver
from coop_qp.scenario.assembly import assemble
from coop_qp.scenario.task_file import Scenario, load_scenario
from coop_qp.simulation.runner import LoopSettings, run_closed_loop

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
CLOSED_FORM = ("alpha", "equal", "non_squeezing", "min_torque", "pinv", "alpha_load")
QP_ALLOCATORS = ("qp", "qp_minimax")


def ring_task(n_arms: int) -> str:
    """A task file: ``n_arms`` Pandas, half on each long side of a box 0.3 m per pair of
    arms long, 1.5 kg per arm, the heavy task's grasps (hand z into the box) and motion."""
    per_side = n_arms // 2
    length = 0.3 * per_side
    robots = []
    for k in range(n_arms):
        side = -1.0 if k % 2 == 0 else 1.0
        xo = -length / 2 + 0.15 + 0.3 * (k // 2)
        robots.append(
            f'[[robots]]\nname = "panda{k}"\nmodel = "panda"\n'
            f"base = {{ xyz = [{xo:.4f}, {0.5 * side:.4f}, 0.0], rpy = [0.0, 0.0, 0.0] }}\n"
            f"grasp = {{ xyz = [{xo:.4f}, {0.15 * side:.4f}, 0.0], "
            f"rpy = [{1.5708 * side}, 0.0, 0.0] }}\n"
        )
    return (
        f'name = "line_{n_arms}_panda"\nduration = 2.5\ndt = 0.001\n'
        f"[object]\nmass = {1.5 * n_arms}\nsize = [{length}, 0.3, 0.2]\ncom = [0.0, 0.0, 0.0]\n"
        "pose = { xyz = [0.45, 0.0, 0.35], rpy = [0.0, 0.0, 0.0] }\n"
        + "\n".join(robots)
        + '\n[trajectory]\ntype = "min_jerk"\n'
        "displacement = { xyz = [0.1, 0.0, 0.08], rpy = [0.0, 0.0, 0.1] }\n"
        "start = 0.3\ntime = 1.5\n"
        '[controller]\ntype = "qp"\nallocator = "alpha"\n'
    )


def scenario_for(n_arms: int, tmp: Path) -> Scenario:
    if n_arms == 2:
        return load_scenario("heavy_two_panda")
    path = tmp / f"line_{n_arms}_panda.toml"
    path.write_text(ring_task(n_arms))
    return load_scenario(path)


def with_controller(sc: Scenario, controller: str, allocator: str | None = None) -> Scenario:
    """The scenario with another controller type (its defaults) and allocator."""
    ctl = sc.controller
    if controller != ctl.type:
        from coop_qp.controllers.registry import controller_entry

        ctl = dataclasses.replace(
            ctl, type=controller, params=controller_entry(controller).params()
        )
    if allocator is not None:
        ctl = dataclasses.replace(ctl, allocator=allocator)
    return dataclasses.replace(sc, controller=ctl)


def record(sc: Scenario, ticks: int) -> tuple[list[float], list[TeamState], float]:
    """States of a closed-loop run with the QP controller, and its real-time factor."""
    a = assemble(sc)
    scene = make_scene(a)
    duration = (ticks + 200) * sc.dt
    start = time.perf_counter()
    log = run_closed_loop(scene, a.controller, a.q0, LoopSettings(duration))
    wall = time.perf_counter() - start
    if log.status != "ok":
        raise RuntimeError(f"{sc.name}: the recording run ended with {log.status}")
    states = [
        TeamState(tuple(q[k] for q in log.q), tuple(qd[k] for qd in log.qd))
        for k in range(log.ticks)
    ]
    return [float(x) for x in log.t], states, duration / wall


def realtime_factors(scenarios: list[Scenario], duration: float, repeats: int = 3) -> list[float]:
    """Simulated time / wall time of closed-loop runs of ``duration`` [s] per scenario: the
    median of ``repeats`` rounds (each round runs every scenario once, interleaved like
    the ticks) after one warm-up round (the first run in a process pays one-off costs)."""
    factors: list[list[float]] = [[] for _ in scenarios]
    for k in range(repeats + 1):
        for i, sc in enumerate(scenarios):
            a = assemble(sc)
            scene = make_scene(a)
            start = time.perf_counter()
            log = run_closed_loop(scene, a.controller, a.q0, LoopSettings(duration))
            wall = time.perf_counter() - start
            if k > 0:
                factors[i].append(log.t.size * sc.dt / wall)
    return [float(np.median(f)) for f in factors]


ROUNDS = 10  # every row's ticks are measured in this many interleaved rounds


@dataclasses.dataclass
class Timed:
    """One row to time: ``fn(t, state)`` over recorded states, and what it reports.

    ``timer`` (a :class:`SolveTimer`) is entered around each round of this row only."""

    fn: Callable[[float, TeamState], object]
    times: list[float]
    states: list[TeamState]
    meta: dict[str, Any]
    timer: SolveTimer | None = None
    naive: Timed | None = None
    ctrl: Any = None  # the controller of a row that asks for its compiled path
    samples: list[np.ndarray] = dataclasses.field(default_factory=list)

    def warm_up(self) -> None:
        for k in range(200):
            self.fn(self.times[k], self.states[k])

    def round(self, start: int, n: int) -> None:
        """Time ticks ``start .. start + n`` of the replay (cycling over the recording)."""
        out = np.empty(n)
        span = len(self.states) - 200
        fn, times, states = self.fn, self.times, self.states
        for j in range(n):
            k = 200 + (start + j) % span
            t0 = time.perf_counter()
            fn(times[k], states[k])
            out[j] = time.perf_counter() - t0
        self.samples.append(out * 1e6)

    @property
    def us(self) -> np.ndarray:
        return np.concatenate(self.samples)


def measure(rows: list[Timed], ticks: int) -> None:
    """Every row's ``ticks`` in :data:`ROUNDS` interleaved rounds (row 1's first round, row
    2's first round, ...), so that a few seconds of load from elsewhere on the machine
    falls on every row alike instead of on the rows that happened to run then."""
    every = [r for row in rows for r in (row, row.naive) if r is not None]
    for r in every:
        r.warm_up()
    per = max(ticks // ROUNDS, 1)
    for k in range(ROUNDS):
        for r in every:
            if r.timer is None:
                r.round(k * per, per)
            else:
                with r.timer:
                    r.round(k * per, per)


def pinocchio_calls(sc: Scenario) -> Callable[[float, TeamState], object]:
    """The Pinocchio calls of all arms (terms, frame kinematics) of one tick: the floor."""
    arms = assemble(sc).arms

    def tick(t: float, s: TeamState) -> None:
        for a, q, qd in zip(arms, s.q, s.qd, strict=True):
            pin.computeAllTerms(a.model, a.data, q, qd)
            pin.updateFramePlacement(a.model, a.data, a.ee_frame)
            pin.getFrameClassicalAcceleration(a.model, a.data, a.ee_frame, _LWA)
            pin.getFrameVelocity(a.model, a.data, a.ee_frame, _LWA)
            pin.getFrameJacobian(a.model, a.data, a.ee_frame, _LWA)

    return tick


class SolveTimer:
    """Times the solver's own call inside a controller's ticks: ProxQP's ``solve`` (via
    ``ProxQPSolver._run``) and the ``daqp.solve`` call of :class:`DaqpSolver`."""

    def __init__(self) -> None:
        self.seconds = 0.0
        self._orig = ProxQPSolver._run
        self._orig_daqp = DaqpSolver.solve

    def __enter__(self) -> SolveTimer:
        timer = self

        def run(solver: ProxQPSolver) -> tuple[bool, str]:
            start = time.perf_counter()
            out = timer._orig(solver)
            timer.seconds += time.perf_counter() - start
            return out

        def solve_daqp(solver: DaqpSolver, problem: Any) -> Any:
            inner = solver._solve
            if not getattr(inner, "timed", False):

                def timed(*args: Any, **kw: Any) -> Any:
                    start = time.perf_counter()
                    out = inner(*args, **kw)
                    timer.seconds += time.perf_counter() - start
                    return out

                timed.timed = True  # type: ignore[attr-defined]
                solver._solve = timed
            return timer._orig_daqp(solver, problem)

        ProxQPSolver._run = run  # type: ignore[method-assign]
        DaqpSolver.solve = solve_daqp  # type: ignore[method-assign]
        return self

    def __exit__(self, *exc: object) -> None:
        ProxQPSolver._run = self._orig  # type: ignore[method-assign]
        DaqpSolver.solve = self._orig_daqp  # type: ignore[method-assign]


def naive_qp(ctrl: QPController) -> Callable[[float, TeamState], object]:
    """The straightforward tick: numpy rebuild of the same QP + ``qpsolvers.solve_qp`` with
    the backend of the controller's hard stage (ProxQP at ``eps_abs = 1e-9``, DAQP at its
    tolerances)."""
    import qpsolvers

    backend = ctrl.backends[0]
    settings = {"eps_abs": 1e-9} if backend is Backend.PROXQP else BACKEND_SETTINGS[backend]

    def tick(t: float, state: TeamState) -> object:
        model = ctrl.tick(t, state)
        p = build_problem(ctrl.layout, model, ctrl.settings)
        G = np.vstack([p.C, -p.C])
        h = np.concatenate([p.u, -p.l])
        x = qpsolvers.solve_qp(p.H, p.g, G, h, p.A, p.b, solver=backend.value, **settings)
        return decode(ctrl.layout, model, x).torques

    return tick


def row(controller: str, allocator: str | None, arms: int, us: np.ndarray, **kw: Any) -> dict:
    out = {
        "controller": controller,
        "allocator": allocator,
        "arms": arms,
        "median_us": float(np.median(us)),
        "p99_us": float(np.percentile(us, 99)),
        "floor_us": None,
        "naive_median_us": None,
        "realtime_factor": None,
        "solver_us": None,
    }
    out.update(kw)
    return out


def bench_team(n_arms: int, ticks: int, tmp: Path, closed_loop_s: float) -> list[dict]:
    sc = scenario_for(n_arms, tmp)
    times, states, _ = record(with_controller(sc, "qp"), ticks)
    timed: list[Timed] = [Timed(pinocchio_calls(sc), times, states, {"controller": "pinocchio"})]
    # QP controller (its default solver = "auto": DAQP for the QP, ProxQP for the
    # relaxation): fast path (where it applies), reference path, naive implementation;
    # then the fast path with ProxQP for every stage (solver = "proxqp").
    qp_sc = with_controller(sc, "qp")
    proxqp_sc = dataclasses.replace(
        qp_sc,
        controller=dataclasses.replace(
            qp_sc.controller,
            params=dataclasses.replace(qp_sc.controller.params, solver=Backend.PROXQP),
        ),
    )
    closed_loop: dict[int, Scenario] = {}  # row index -> the closed-loop run it reports
    for name, path, s in (("qp", "fast", qp_sc), ("qp", "reference", qp_sc),
                          ("qp (proxqp)", "fast", proxqp_sc)):  # fmt: skip
        ctrl = assemble(s).controller
        assert isinstance(ctrl, QPController)
        if path == "reference":
            ctrl.fast = None
        ctrl.reset(states[0])
        qp_row = Timed(ctrl.compute, times, states, {"controller": name, "path": path},
                       timer=SolveTimer(), ctrl=ctrl if path == "fast" else None)  # fmt: skip
        if path == "fast" or ctrl.fast_path_refusal is not None:
            ref = assemble(s).controller
            assert isinstance(ref, QPController)
            ref.reset(states[0])
            qp_row.naive = Timed(naive_qp(ref), times, states, {})
            closed_loop[len(timed)] = s
        timed.append(qp_row)
    # The augmented-object controller with every allocator.
    for alloc, path in [(a, "fast") for a in CLOSED_FORM + QP_ALLOCATORS] + [
        ("alpha", "reference")
    ]:
        s = with_controller(sc, "augmented_object", alloc)
        ctrl = assemble(s).controller
        if path == "reference":
            ctrl.fast = None  # type: ignore[attr-defined]
        ctrl.reset(states[0])
        if alloc == "alpha" and path == "fast":
            closed_loop[len(timed)] = s
        meta = {"controller": "augmented_object", "allocator": alloc, "path": path}
        timed.append(Timed(ctrl.compute, times, states, meta,
                           ctrl=ctrl if path == "fast" else None))  # fmt: skip
    if n_arms == 2:
        # The qp controller on friction pads (the heavy task's box held by two pads: cone
        # rows, centring cost, the wrench feedback), on its own recorded states.
        pads = with_controller(load_scenario("heavy_two_panda_pads"), "qp")
        p_times, p_states, _ = record(pads, ticks)
        ctrl = assemble(pads).controller
        assert isinstance(ctrl, QPController)
        ctrl.reset(p_states[0])
        meta = {"controller": "qp (pads)", "path": "fast"}
        timed.append(Timed(ctrl.compute, p_times, p_states, meta, timer=SolveTimer(), ctrl=ctrl))
        for path in ("fast", "reference"):
            ctrl = assemble(with_controller(sc, "qp_minimax")).controller
            if path == "reference":
                ctrl.fast = None  # type: ignore[attr-defined]
            ctrl.reset(states[0])
            meta = {"controller": "qp_minimax", "path": path}
            timed.append(Timed(ctrl.compute, times, states, meta, timer=SolveTimer(),
                               ctrl=ctrl if path == "fast" else None))  # fmt: skip
        ad = load_scenario("adaptive_two_panda")
        a_times, a_states, _ = record(with_controller(ad, "qp"), ticks)
        for path in ("fast", "reference"):
            ctrl = assemble(ad).controller
            if path == "reference":
                ctrl.fast = None  # type: ignore[attr-defined]
            ctrl.reset(a_states[0])
            if path == "fast":
                closed_loop[len(timed)] = ad
            meta = {"controller": "adaptive", "path": path}
            timed.append(Timed(ctrl.compute, a_times, a_states, meta,
                               ctrl=ctrl if path == "fast" else None))  # fmt: skip
    measure(timed, ticks)
    factors = realtime_factors(list(closed_loop.values()), closed_loop_s)
    pin_floor = float(np.median(timed[0].us))
    rows = [row("pinocchio", None, n_arms, timed[0].us, path="floor")]
    for k, t in enumerate(timed[1:], start=1):
        m = t.meta
        kw: dict[str, Any] = {"floor_us": pin_floor, "path": m["path"]}
        if t.timer is not None:
            solve_us = t.timer.seconds / t.us.size * 1e6
            kw.update(floor_us=pin_floor + solve_us, solver_us=solve_us)
        if t.naive is not None:
            kw["naive_median_us"] = float(np.median(t.naive.us))
        if k in closed_loop:
            kw["realtime_factor"] = factors[list(closed_loop).index(k)]
        why = declined(t.ctrl)
        if why is not None:
            kw.update(path="declined", declined=why)
        rows.append(row(m["controller"], m.get("allocator"), n_arms, t.us, **kw))
    return rows


def declined(ctrl: Any) -> str | None:
    """Why a controller asked for its compiled path did not run it on every tick of its
    row (warm-up included), or None when it did (or the row asks for no compiled path)."""
    if ctrl is None:
        return None
    if ctrl.fast_path is None:
        return str(ctrl.fast_path_refusal)
    if ctrl.reference_ticks:
        return f"{ctrl.fast_path} declined {ctrl.reference_ticks} ticks (the reference ran)"
    return None


def row_name(r: dict) -> str:
    """A row as the table names it: controller, allocator, arms."""
    alloc = f"/{r['allocator']}" if r["allocator"] else ""
    return f"{r['controller']}{alloc}, {r['arms']} arms"


def cpu_name() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
        for line in out.splitlines():
            if line.startswith("Model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def fmt(v: float | None, digits: int = 0) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path)
    parser.add_argument("--ticks", type=int, default=2000)
    parser.add_argument("--arms", default="2,4,8")
    parser.add_argument("--closed-loop", type=float, default=1.0, help="closed-loop run [s]")
    args = parser.parse_args()
    rows: list[dict] = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in (int(x) for x in args.arms.split(",")):
            try:
                rows += bench_team(n, args.ticks, Path(tmp), args.closed_loop)
            except Exception as exc:  # noqa: BLE001 - report, keep the other teams' rows
                print(f"{n} arms: {type(exc).__name__}: {exc}")
    print(f"CPU: {cpu_name()}, {len(__import__('os').sched_getaffinity(0))} cores available")
    print(
        "| controller | allocator | arms | path | median [us] | p99 [us] | floor [us] | "
        "tick/floor | naive [us] | naive/tick | real time x |\n"
        "|---|---|---:|---|---:|---:|---:|---:|---:|---:|---:|"
    )
    for r in rows:
        floor, naive = r["floor_us"], r["naive_median_us"]
        print(
            f"| {r['controller']} | {r['allocator'] or '-'} | {r['arms']} | {r.get('path')} | "
            f"{r['median_us']:.0f} | {r['p99_us']:.0f} | {fmt(floor)} | "
            f"{fmt(r['median_us'] / floor if floor else None, 1)} | {fmt(naive)} | "
            f"{fmt(naive / r['median_us'] if naive else None, 2)} | "
            f"{fmt(r['realtime_factor'], 2)} |"
        )
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    bad = [r for r in rows if r.get("declined")]
    for r in bad:
        print(f"bench_tick: {row_name(r)} declined its compiled path: {r['declined']}",
              file=sys.stderr)  # fmt: skip
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
