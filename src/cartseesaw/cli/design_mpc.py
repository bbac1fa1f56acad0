"""``cartseesaw design mpc``: the MPC problem's size and its measured solve times.

Registered by :mod:`cartseesaw.cli.design` (one hook). The solve times are measured here, on a
closed-loop run of the controller (a set-point step across the stroke, then a load-torque pulse
that pushes the cart onto its stroke constraint), every solve timed with ``perf_counter_ns``.
"""

from __future__ import annotations

import argparse
import time
from typing import Any


class SolveTimer:
    """Wraps a QP solver: times each ``solve`` [ns] and keeps the iterations."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.times: list[int] = []
        self.iterations: list[int] = []

    def solve(self, vectors, warm_w, warm_y):
        """Solve through the wrapped solver, timed."""
        t0 = time.perf_counter_ns()
        sol = self.inner.solve(vectors, warm_w, warm_y)
        self.times.append(time.perf_counter_ns() - t0)
        self.iterations.append(sol.iterations)
        return sol


def percentiles_us(ns: list[int]) -> dict[str, float]:
    """p50, p99 and max of times in ns, in µs."""
    import numpy as np

    a = np.asarray(ns, dtype=float) / 1e3
    return {
        "p50_us": float(np.percentile(a, 50)),
        "p99_us": float(np.percentile(a, 99)),
        "max_us": float(a.max()),
    }


def register(dsub: argparse._SubParsersAction, common) -> None:
    """Add ``design mpc`` to the ``design`` actions."""
    mp = dsub.add_parser("mpc", help="MPC problem size and measured QP solve times")
    mp.add_argument(
        "--set",
        dest="settings",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an mpc setting (repeatable), e.g. --set horizon=30 --set solver=osqp",
    )
    mp.add_argument(
        "--duration", type=float, default=4.0, metavar="S", help="closed-loop run timed [s]"
    )
    mp.add_argument(
        "--pulse-limit",
        type=float,
        metavar="R_STAR",
        help="also compute the largest 0.3 s load-torque pulse at r* [m] that any admissible "
        "input, and this mpc, keep inside the stroke (docs/mpc.md)",
    )
    mp.add_argument(
        "--pulse-duration", type=float, default=0.3, metavar="S", help="pulse length [s]"
    )
    common(mp)
    mp.set_defaults(func=run_mpc)


def run_mpc(args: argparse.Namespace) -> int:
    """Build the controller, print its QP's size, time a closed-loop run of it."""
    import numpy as np

    from ..controllers.registry import make_controller
    from ..disturbances import Disturbance, Pulse
    from ..errors import field_error
    from ..params import preset
    from ..plant import CartSeesawPlant
    from ..sim import simulate
    from ..trajectories import SetPointSequence
    from ._common import parse_assignment, print_json

    if not args.duration > 0:
        raise field_error("--duration", args.duration, "a duration > 0 [s]")
    rig = preset(args.rig)
    settings = dict(parse_assignment(s, "--set") for s in args.settings)
    settings.setdefault("at", args.at)
    ctl = make_controller("mpc", rig, settings)
    timer = SolveTimer(ctl.solver)
    ctl.solver = timer
    start = 0.9 * ctl.qp.r_max
    eq = CartSeesawPlant(rig.seesaw).equilibrium(-start)
    half = 0.5 * args.duration
    res = simulate(
        rig,
        ctl,
        x0=(-start, 0.0, eq.theta, 0.0),
        reference=SetPointSequence(((0.0, -start), (0.05, start))),
        duration=args.duration,
        disturbance=Disturbance(
            (Pulse(channel="load_torque", start=half, value=0.4, duration=0.3),)
        ),
    )
    status = res.controller_log["mpc_status"]
    out = {
        "problem": ctl.problem_size(),
        "solver": ctl.solver_name,
        "samples": len(timer.times),
        "solve_time": percentiles_us(timer.times),
        "iterations_mean": float(np.mean(timer.iterations)),
        "iterations_max": int(max(timer.iterations)),
        "fallbacks": int(np.sum(status == 1)),
        "max_abs_r": float(np.nanmax(np.abs(res.states[:, 0]))),
    }
    if args.pulse_limit is not None:
        out["pulse_limit"] = _pulse_limit(rig, settings, ctl, args)
    if args.json:
        print_json(out)
        return 0
    p = out["problem"]
    print(f"MPC at r* = {ctl.r_at * 1e3:+.2f} mm, solver {ctl.solver_name}")
    print(
        f"  prediction: {p['horizon_steps']} steps of {p['dt_pred'] * 1e3:g} ms "
        f"({p['horizon_s']:g} s), {p['moves']} moves, blocks {p['blocks']}"
    )
    print(
        f"  QP: {p['variables']} variables ({p['moves']} moves + {p['slacks']} slack), "
        f"{p['bounds']} bounds, {p['constraint_rows']} constraint rows"
    )
    print(f"  limits: |r| <= {ctl.qp.r_max * 1e3:g} mm (soft), |F| <= {ctl.force_max:g} N (hard)")
    t = out["solve_time"]
    print(
        f"  measured on {out['samples']} solves of a {args.duration:g} s closed-loop run "
        f"(step {-start * 1e3:.0f} -> {start * 1e3:.0f} mm, 0.4 N*m pulse at t = {half:g} s):"
    )
    print(
        f"    solve time p50 {t['p50_us']:.0f} µs, p99 {t['p99_us']:.0f} µs, "
        f"max {t['max_us']:.0f} µs; iterations mean {out['iterations_mean']:.1f}, "
        f"max {out['iterations_max']}; fallbacks {out['fallbacks']}"
    )
    print("  (one run on this machine, as loaded as it is now; benchmarks/bench_mpc.py compares)")
    if "pulse_limit" in out:
        lim = out["pulse_limit"]
        print(
            f"  largest {lim['duration']:g} s load-torque pulse at r* = {lim['r_star'] * 1e3:g} mm "
            f"with |F| <= {lim['force_max']:g} N:"
        )
        print(f"    some admissible input exists (pulse known at onset): {lim['feasible']:.3f} N*m")
        print(f"    this mpc keeps the cart off the stops:              {lim['mpc']:.3f} N*m")
    return 0


def _pulse_limit(rig, settings, ctl, args) -> dict[str, float]:
    from ..analysis.constrained import largest_feasible_pulse, largest_pulse_held
    from ..controllers.registry import make_controller
    from ..errors import field_error

    half = rig.seesaw.half_stroke
    if not abs(args.pulse_limit) < half:
        raise field_error("--pulse-limit", args.pulse_limit, f"a cart position |r*| < {half:g} m")
    if not args.pulse_duration > 0:
        raise field_error("--pulse-duration", args.pulse_duration, "a duration > 0 [s]")
    kw = {"r_star": args.pulse_limit, "duration": args.pulse_duration}
    fresh = make_controller("mpc", rig, settings)
    return {
        **kw,
        "force_max": ctl.force_max,
        "feasible": largest_feasible_pulse(rig, force_max=ctl.force_max, **kw),
        "mpc": largest_pulse_held(rig, fresh, **kw),
    }
