"""Benchmark the whole-body QP: solve time and iterations per backend, eliminated vs explicit
torques, on QPs recorded from one closed-loop MuJoCo run.

    python benchmarks/bench_qp.py                       # heavy_two_panda, every tick
    python benchmarks/bench_qp.py --task two_panda_box --every 2 --variant qp_minimax

The run is simulated once with the task's QP controller; the joint states of every
``--every``-th tick are kept, and each formulation rebuilds its QP from the same states.
Every backend then solves the same sequence of QPs (ProxQP persistent and warm started,
the qpsolvers backends called afresh each time), so all figures come from one run on one
machine. Times are wall times of one solve including the problem update (ProxQP) or the
conversion to qpsolvers' form. Torque errors are relative to quadprog (active-set, exact
up to rounding): ``max |tau - tau_quadprog| / max |tau_quadprog|``. ``cond`` is the
condition numbers of the KKT matrix of the active set at quadprog's solution and of
the reduced Hessian on that active set's null space (medians).
Prints markdown tables.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from coop_qp.api import make_scene
from coop_qp.controllers.qp import QPController, QPParams
from coop_qp.qp.cooperative.formulation import build_problem, decode, make_layout
from coop_qp.qp.cooperative.layout import TorqueFormulation
from coop_qp.qp.cooperative.model import TickModel
from coop_qp.qp.problem import QPProblem, QPSolution
from coop_qp.qp.solver import Backend, QPSolver, Tolerances, make_solver
from coop_qp.scenario.assembly import assemble
from coop_qp.scenario.task_file import load_scenario
from coop_qp.simulation.runner import LoopSettings, run_closed_loop

BACKENDS = ("proxqp", "daqp", "quadprog", "osqp", "clarabel", "piqp")


def record(task: str, variant: str, duration: float | None) -> tuple[QPController, list[TickModel]]:
    """Run the task's QP controller in MuJoCo; return it and every tick's model."""
    sc = load_scenario(task)
    params = sc.controller.params if sc.controller.type in ("qp", "qp_minimax") else QPParams()
    sc = dataclasses.replace(
        sc, controller=dataclasses.replace(sc.controller, type=variant, params=params)
    )
    asm = assemble(sc)
    ctrl = asm.controller
    assert isinstance(ctrl, QPController)
    ctrl.fast = None  # the readable path: it builds the tick models this benchmark records
    ticks: list[TickModel] = []
    original = ctrl.tick

    def tick(t: float, state: object) -> TickModel:
        model = original(t, state)  # type: ignore[arg-type]
        ticks.append(model)
        return model

    ctrl.tick = tick  # type: ignore[method-assign]
    log = run_closed_loop(
        make_scene(asm), ctrl, asm.q0, LoopSettings(duration or sc.duration), task=task
    )
    if log.status != "ok":
        raise SystemExit(f"the recording run failed: {log.status}")
    return ctrl, ticks


def conditioning(p: QPProblem, s: QPSolution, tol: float = 1e-9) -> tuple[float, float]:
    """Condition numbers of the KKT matrix of the active set at ``s`` and of the reduced
    Hessian ``Z^T H Z`` (``Z`` an orthonormal basis of the active constraints' null space)."""
    rows = [p.A]
    if p.n_in:
        rows.append(p.C[np.abs(s.z) > tol])
    if p.has_box:
        rows.append(np.eye(p.n)[np.abs(s.z_box) > tol])
    G = np.vstack(rows)
    m = G.shape[0]
    K = np.block([[p.H, G.T], [G, np.zeros((m, m))]])
    _, sv, Vt = np.linalg.svd(G)
    rank = int(np.sum(sv > 1e-10 * sv[0]))
    Z = Vt[rank:].T
    return float(np.linalg.cond(K)), float(np.linalg.cond(Z.T @ p.H @ Z))


def percentile(x: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(x, dtype=float), q)) if x else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", default="heavy_two_panda")
    parser.add_argument("--variant", default="qp", choices=("qp", "qp_minimax"))
    parser.add_argument("--duration", type=float, default=None, help="[s] default: the task's")
    parser.add_argument("--every", type=int, default=1, help="keep every k-th tick")
    parser.add_argument("--backends", default=",".join(BACKENDS))
    parser.add_argument("--eps", default="1e-5,1e-7,1e-9,1e-10", help="ProxQP eps_abs sweep")
    args = parser.parse_args()

    ctrl, ticks = record(args.task, args.variant, args.duration)
    ticks = ticks[:: args.every]
    print(f"# bench_qp: {args.task}, {args.variant}, {len(ticks)} QPs from one closed-loop run\n")

    rows = []
    ref_torques: dict[str, list[np.ndarray]] = {}
    for formulation in TorqueFormulation:
        settings = dataclasses.replace(ctrl.settings, torques=formulation)
        layout = make_layout(ctrl.team.dofs, settings)
        start = time.perf_counter()
        problems = [build_problem(layout, tk, settings) for tk in ticks]
        build_us = (time.perf_counter() - start) / len(ticks) * 1e6
        p0 = problems[0]
        dims = f"n={p0.n}, n_eq={p0.n_eq}, n_in={p0.n_in}, box={int(p0.has_box)}"
        reference = make_solver(Backend.QUADPROG)
        ref = [reference.solve(p) for p in problems]
        ref_tau = [
            np.concatenate(decode(layout, tk, s.x).torques)
            for tk, s in zip(ticks, ref, strict=True)
        ]
        ref_torques[formulation.value] = ref_tau
        conds = np.array([conditioning(p, s) for p, s in zip(problems, ref, strict=True)])
        cond_kkt, cond_reduced = np.median(conds, axis=0)
        solvers: list[tuple[str, QPSolver]] = []
        for name in args.backends.split(","):
            if name == "proxqp":
                for eps in (float(e) for e in args.eps.split(",")):
                    tol = Tolerances(eps_abs=eps, check_primal=1.0, check_dual=1.0)
                    solvers.append((f"proxqp eps={eps:g}", make_solver(Backend.PROXQP, tol)))
            else:
                solvers.append((name, make_solver(Backend(name))))
        for label, solver in solvers:
            times, iters, errors, failed = [], [], [], 0
            for p, tk, tr in zip(problems, ticks, ref_tau, strict=True):
                s = solver.solve(p)
                times.append(s.solve_time_us)
                iters.append(s.iterations)
                if not s.found:
                    failed += 1
                    continue
                tau = np.concatenate(decode(layout, tk, s.x).torques)
                errors.append(float(np.max(np.abs(tau - tr)) / np.max(np.abs(tr))))
            rows.append(
                (
                    formulation.value,
                    label,
                    percentile(times, 50),
                    percentile(times, 99),
                    percentile(iters, 50),
                    percentile(iters, 99),
                    max(errors) if errors else float("nan"),
                    failed,
                )
            )
        print(
            f"- {formulation.value}: {dims}; build {build_us:.0f} us per QP; "
            f"condition numbers (median): KKT {cond_kkt:.3g}, reduced Hessian {cond_reduced:.3g}"
        )
    diff = max(
        float(np.max(np.abs(a - b)) / np.max(np.abs(b)))
        for a, b in zip(ref_torques["eliminated"], ref_torques["explicit"], strict=True)
    )
    print(f"- eliminated vs explicit (quadprog): torques agree to {diff:.2g} (relative)\n")
    print(
        "| torques | solver | solve median [us] | solve p99 [us] | iter median | iter p99 "
        "| max torque error vs quadprog | failed |"
    )
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for f, label, t50, t99, i50, i99, err, failed in rows:
        print(
            f"| {f} | {label} | {t50:.0f} | {t99:.0f} | {i50:.0f} | {i99:.0f} | {err:.1e} "
            f"| {failed} |"
        )


if __name__ == "__main__":
    main()
