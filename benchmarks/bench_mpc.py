"""QP solvers side by side on the ``mpc`` controller's own problem, and the runner's lateness.

1. **Closed loop, per solver.** The ``constrained`` experiment (14 s, 14,001 samples at 1 ms:
   a 200 mm step and a load-torque pulse that drives the cart onto its stroke constraint) with
   ``mpc`` using each solver in turn. Every controller step and every QP solve is timed
   (``perf_counter_ns``): p50/p99/max per sample, iterations, the largest |r|, fallbacks.
2. **Same QPs, per solver.** The QP vectors of the DAQP run are replayed through every solver
   (each warm-started from its own previous solution, as in the loop), so they solve exactly
   the same problems: time per solve and agreement max |w − w_ref| with the reference, PIQP
   at 1e-12. By default the QPs of the pulse (t = 7.5..10.5 s, constraints active).
3. **Real-time runner.** ``cartseesaw run``'s loop at 1 kHz with ``mpc`` against the virtual rig
   in its own process (``ProcessRig``): p50/p99/max lateness and the controller's execution time.

    PYTHONPATH=src python3 benchmarks/bench_mpc.py                 # all three parts
    PYTHONPATH=src python3 benchmarks/bench_mpc.py --rt-duration 0 # skip the runner part
    PYTHONPATH=src python3 benchmarks/bench_mpc.py --solvers daqp --fifo 10  # real-time priority

Results go in docs/benchmarks.md ("MPC"). The machine is shared: the load average is printed.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from cartseesaw.controllers.mpc_qp import SOLVERS, make_solver
from cartseesaw.controllers.registry import make_controller
from cartseesaw.experiments import load_experiment

REFERENCE_SOLVER = "piqp"
REFERENCE_TOL = 1e-12


class TimedSolver:
    """Wraps a controller's QP solver: records the vectors, the time and the iterations."""

    def __init__(self, inner, record: bool) -> None:
        self.inner = inner
        self.record = record
        self.times: list[int] = []
        self.iters: list[int] = []
        self.vectors: list[tuple] = []

    def solve(self, vectors, warm_w, warm_y):
        if self.record:
            self.vectors.append(tuple(np.array(v) for v in vectors))
        t0 = time.perf_counter_ns()
        sol = self.inner.solve(vectors, warm_w, warm_y)
        self.times.append(time.perf_counter_ns() - t0)
        self.iters.append(sol.iterations)
        return sol


REST_EVERY = 500
"""Under --fifo, sleep REST_S after every REST_EVERY steps (outside the timing): the kernel
throttles a real-time task that runs more than 0.95 s of every second (sched_rt_runtime_us), which
would show as a 50 ms stall. The real-time runner sleeps every period and never meets it."""
REST_S = 0.1


class TimedController:
    """Delegates to a controller and times every ``step`` (the per-sample cost in the loop)."""

    rest = False

    def __init__(self, inner) -> None:
        self.inner = inner
        self.name = inner.name
        self.log_names = inner.log_names
        self.times: list[int] = []

    def initial_state(self):
        return self.inner.initial_state()

    def step(self, state, measurement, reference, t):
        t0 = time.perf_counter_ns()
        out = self.inner.step(state, measurement, reference, t)
        self.times.append(time.perf_counter_ns() - t0)
        if self.rest and len(self.times) % REST_EVERY == 0:
            time.sleep(REST_S)
        return out

    def log_values(self, state):
        return self.inner.log_values(state)

    def describe(self):
        return self.inner.describe()


def pct(ns: list[int]) -> tuple[float, float, float]:
    a = np.asarray(ns, dtype=float) / 1e3
    return float(np.percentile(a, 50)), float(np.percentile(a, 99)), float(a.max())


def closed_loop(solver: str, record: bool = False):
    spec = load_experiment("constrained")
    entry = spec.entry("mpc")
    scenario = spec.scenario_for(entry).replace(controller_settings={"solver": solver})
    rig = scenario.rig()
    ctl = make_controller("mpc", rig, scenario.controller_settings)
    timed_qp = TimedSolver(ctl.solver, record)
    ctl.solver = timed_qp
    timed = TimedController(ctl)
    from cartseesaw.sim import simulate

    res = simulate(
        rig,
        timed,
        x0=scenario.x0,
        reference=scenario.reference,
        duration=scenario.duration,
        timing=scenario.timing,
        disturbance=scenario.disturbance,
    )
    return ctl, timed, timed_qp, res


def replay(ctl, vectors, solver: str, tol: float):
    s = make_solver(solver, ctl.qp, tol)
    w = y = None
    ws, times, iters, ok = [], [], [], 0
    for v in vectors:
        t0 = time.perf_counter_ns()
        sol = s.solve(v, w, y)
        times.append(time.perf_counter_ns() - t0)
        iters.append(sol.iterations)
        ok += sol.ok
        w, y = (sol.w, sol.y) if sol.ok else (None, None)
        ws.append(np.array(sol.w))
    return np.array(ws), times, iters, ok


def realtime(duration: float, priority: int) -> dict:
    from cartseesaw.rig import Limits, Runner, RunnerSettings
    from cartseesaw.rig.process import ProcessRig
    from cartseesaw.scenario import scenario_from_dict

    scenario = scenario_from_dict(
        {
            "initial": {"r_mm": 40.0},
            "controller": {"name": "mpc", "stroke_margin": 0.015},
            "reference": {"setpoint_mm": 90.0},
            "disturbance": [
                {"channel": "load_torque", "start": 2.0, "value": 0.4, "duration": 0.3}
            ],
            "params": {"force_limit": 5.0},
            "sim": {"duration": duration, "seed": 1},
        }
    )
    rig_params = scenario.rig()
    # the runner's default limit is |r| <= 110 mm: keep mpc's own limit inside it (105 mm)
    controller = make_controller("mpc", rig_params, {"stroke_margin": 0.015})
    settings = RunnerSettings(
        dt=1e-3, spin=3e-4, realtime_priority=priority, max_lateness=10.0, max_late_periods=10**9
    )
    with ProcessRig(scenario, realtime_priority=priority) as rig:
        runner = Runner(
            rig,
            controller,
            rig_params=rig_params,
            reference=scenario.reference,
            duration=duration,
            settings=settings,
            limits=Limits(),
        )
        out = runner.run()
    applied = next(e for e in out.events if e["event"] == "os")
    return {**out.timing, "status": out.status, "priority": applied["realtime_priority"]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--solvers", default=",".join(SOLVERS), help="solvers of the replay (part 2)")
    ap.add_argument(
        "--loop-solvers",
        default="daqp,osqp,piqp",
        help="solvers of the closed loop (part 1); proxsuite needs minutes on a loaded machine",
    )
    ap.add_argument(
        "--replay",
        default="7.5,10.5",
        help="replay the QPs of this time window [s] (the pulse: constraints active)",
    )
    ap.add_argument("--rt-duration", type=float, default=30.0, help="runner run [s]; 0 skips")
    ap.add_argument("--priority", default="0,10", help="SCHED_FIFO priorities for the runner")
    ap.add_argument(
        "--fifo", type=int, default=0, help="run parts 1-2 under SCHED_FIFO at this priority"
    )
    args = ap.parse_args()
    if args.fifo:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.fifo))
        TimedController.rest = True
    solvers = args.solvers.split(",")
    loop_solvers = [s for s in args.loop_solvers.split(",") if s]
    t_lo, t_hi = (float(v) for v in args.replay.split(","))
    print(
        f"# load average {os.getloadavg()}, {os.cpu_count()} CPUs, {time.strftime('%H:%M')}, "
        f"SCHED_FIFO {args.fifo or 'off'} for parts 1-2"
    )
    ref_ctl, _, ref_qp, _ = closed_loop("daqp", record=True)
    print(f"# problem: {ref_ctl.problem_size()}")
    print("\n## closed loop, constrained experiment (14,001 samples)\n")
    print(
        "| solver | step p50 µs | step p99 µs | step max µs | QP p50 µs | QP p99 µs | QP max µs "
        "| iters mean/max | max abs r mm | fallbacks | wall s |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    runs = {}
    for name in loop_solvers:
        t0 = time.perf_counter()
        ctl, timed, tq, res = closed_loop(name)
        wall = time.perf_counter() - t0
        runs[name] = (ctl, tq, res)
        s50, s99, smax = pct(timed.times)
        q50, q99, qmax = pct(tq.times)
        status = res.controller_log["mpc_status"]
        print(
            f"| {name} | {s50:.0f} | {s99:.0f} | {smax:.0f} | {q50:.0f} | {q99:.0f} | {qmax:.0f} "
            f"| {np.mean(tq.iters):.1f}/{max(tq.iters)} | "
            f"{np.nanmax(np.abs(res.states[:, 0])) * 1e3:.2f} | {int(np.sum(status == 1))} "
            f"| {wall:.1f} |",
            flush=True,
        )
    ctl = ref_ctl
    vectors = ref_qp.vectors[int(round(t_lo / 1e-3)) : int(round(t_hi / 1e-3))]
    ref_w, *_ = replay(ctl, vectors, REFERENCE_SOLVER, REFERENCE_TOL)
    print(
        f"\n## the same {len(vectors)} QPs (t = {t_lo:g}..{t_hi:g} s of the daqp run) through "
        "every solver; "
        f"reference {REFERENCE_SOLVER} at eps {REFERENCE_TOL:g}\n"
    )
    print("| solver | p50 µs | p99 µs | max µs | iters mean/max | solved | max abs(w - w_ref) |")
    print("|---|---|---|---|---|---|---|")
    for name in solvers:
        w, times, iters, ok = replay(ctl, vectors, name, None)
        p50, p99, pmax = pct(times)
        err = float(np.max(np.abs(w - ref_w)))
        print(
            f"| {name} | {p50:.0f} | {p99:.0f} | {pmax:.0f} | {np.mean(iters):.1f}/{max(iters)} "
            f"| {ok}/{len(vectors)} | {err:.1e} |",
            flush=True,
        )
    if args.fifo:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    if args.rt_duration > 0:
        print(f"\n## real-time runner, mpc vs ProcessRig, {args.rt_duration:g} s at 1 kHz\n")
        print(
            "| SCHED_FIFO | p50 µs | p99 µs | max µs | late (>0.5 ms) | overruns | missed "
            "| exec p50 µs | exec p99 µs | status |"
        )
        print("|---|---|---|---|---|---|---|---|---|---|")
        for prio in (int(p) for p in args.priority.split(",")):
            r = realtime(args.rt_duration, prio)
            print(
                f"| {r['priority'] or '-'} | {r['lateness_p50_s'] * 1e6:.0f} | "
                f"{r['lateness_p99_s'] * 1e6:.0f} | {r['lateness_max_s'] * 1e6:.0f} | "
                f"{r['late_periods']} | {r['overruns']} | {r['missed_periods']} | "
                f"{r.get('exec_p50_s', float('nan')) * 1e6:.0f} | "
                f"{r['exec_p99_s'] * 1e6:.0f} | {r['status']} |",
                flush=True,
            )
    print(f"\n# load average after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
