"""Cost of the pneumatic rig against the ideal rig, and the sub-step convergence table.

Run from the repository root:

    PYTHONPATH=src python3 benchmarks/bench_pneumatic.py

Prints Markdown (recorded in docs/benchmarks.md, "Pneumatic rig (issue 4)" and "Pneumatic rig
speed and n_sub per rig (issue 11)"). Both rigs run in the same process, side by side, so only
the ratios mean anything across machines. ``--rule`` prints only the n_sub rule's tables
(sim/substeps.py, docs/pneumatic.md); ``--rollout`` only the compiled single rollout and the
exact batch of the pneumatic rig at its default n_sub; ``--lanes`` only the state-step over
lanes (``sim/fast_pneumatic.advance_lanes``) against ``advance_into``, per lane-sample.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from cartseesaw.controllers import StateFeedback
from cartseesaw.disturbances import Disturbance
from cartseesaw.estimators import make_estimator
from cartseesaw.params import PAPER, PNEUMATIC
from cartseesaw.sim import Timing, build_model, simulate
from cartseesaw.sim.model import advance
from cartseesaw.sim.substeps import (
    CANDIDATES,
    REFERENCE_N_SUB,
    converged_n_sub,
    error_table,
    tolerance,
)
from cartseesaw.timing import default_n_sub
from cartseesaw.trajectories import SetPointSequence

GAINS = [6.73, 2.23, -0.38, -0.16]
REF = SetPointSequence(((0.0, 0.0), (2.0, 0.05), (6.0, -0.03)))
DURATION = 10.0
REPEATS = 3


def best_of(fn, repeats=REPEATS):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def closed_loop(rig, estimator, n_sub):
    model = build_model(rig)
    est = make_estimator(estimator, model, 1e-3)
    return simulate(
        model,
        StateFeedback(GAINS, feedforward=True),
        x0=[0.05, 0, 0, 0],
        reference=REF,
        duration=DURATION,
        estimator=est,
        timing=Timing(n_sub=n_sub),
    )


def physics_only(rig, n_sub, duration=DURATION):
    """advance() alone over a scripted input: the compiled physics without the Python loop."""
    model = build_model(rig)
    x = model.initial_state(np.zeros(4))
    times, values = Disturbance().schedule()
    n = int(duration / 1e-3)
    for k in range(n):
        if model.is_pneumatic:
            s = math.sin(2 * math.pi * 2 * k * 1e-3)
            u = np.array([5.0 + s, 5.0 - s, 5.0])
        else:
            u = np.array([0.1 * math.sin(2 * math.pi * 2 * k * 1e-3)])
        x = advance(x, u, k * 1e-3, 1e-3, n_sub, model.pp, model.pa, times, values)
    return x


def physics_compiled(rig, duration=DURATION, h=1e-4):
    """One advance() call over ``duration`` at sub-step ``h``: compiled RK4 only, no Python loop."""
    model = build_model(rig)
    x = model.initial_state(np.zeros(4))
    times, values = Disturbance().schedule()
    u = np.array([5.3, 4.7, 5.0]) if model.is_pneumatic else np.array([0.05])
    return advance(x, u, 0.0, duration, int(round(duration / h)), model.pp, model.pa, times, values)


def open_loop(model, n_sub, duration):
    x = model.initial_state(np.zeros(4))
    times, values = Disturbance().schedule()
    n = int(round(duration / 1e-3))
    xs = np.empty((n + 1, x.size))
    xs[0] = x
    for k in range(n):
        s = math.sin(2 * math.pi * 2 * k * 1e-3)
        u = np.array([5.0 + s, 5.0 - s, 5.0])
        x = advance(x, u, k * 1e-3, 1e-3, n_sub, model.pp, model.pa, times, values)
        xs[k + 1] = x
    return xs


def rule_tables() -> None:
    """The n_sub rule's table for each preset (sim/substeps.py)."""
    for rig in (PAPER, PNEUMATIC):
        model = build_model(rig)
        tol = tolerance(model)
        rows = error_table(rig, CANDIDATES)
        print(
            f"n_sub rule, `{rig.name}` preset: open-loop reference drive 1 s, reference "
            f"n_sub = {REFERENCE_N_SUB}; tolerance {tol['r']:.3g} m, {tol['theta']:.3g} rad"
            + (f", {tol['p']:g} Pa" if model.is_pneumatic else "")
            + f". Rule picks n_sub = {converged_n_sub(rows)} (preset default "
            f"{default_n_sub(rig)})."
        )
        print()
        print(
            "| n_sub | max error r [m] | max error θ [rad] | max error p_a, p_b [Pa] | stress "
            "| within |"
        )
        print("|---|---|---|---|---|---|")
        for row in rows:
            if not math.isfinite(row["r"]):
                print(f"| {row['n_sub']} | diverges | diverges | diverges | not run | no |")
                continue
            p = f"{row['p']:.3g}" if model.is_pneumatic else "—"
            stress = (
                ("finite" if row["stress_finite"] else "diverges") if model.is_pneumatic else "—"
            )
            print(
                f"| {row['n_sub']} | {row['r']:.3g} | {row['theta']:.3g} | {p} | {stress} | "
                f"{'yes' if row['within'] else 'no'} |"
            )
        print()


def rollout_rows() -> None:
    """Compiled single rollout (paper-supervisory, 10 s), exact and fast batches, pneumatic rig."""
    from cartseesaw.controllers import make_controller
    from cartseesaw.sim.batch import simulate_batch

    rig = PNEUMATIC
    ctl = make_controller("paper-supervisory", rig)
    x0 = [0.05, 0, 0, 0]
    print("| pneumatic rig, paper-supervisory, 10 s, dt = 1 ms | n_sub | wall | × real time |")
    print("|---|---|---|---|")
    for n_sub in (default_n_sub(rig), 10):
        timing = Timing(n_sub=n_sub)
        simulate(rig, ctl, x0=x0, duration=0.01, timing=timing, engine="compiled")
        wall = best_of(
            lambda timing=timing: simulate(
                rig, ctl, x0=x0, duration=DURATION, timing=timing, engine="compiled"
            ),
            5,
        )
        print(
            f"| compiled single rollout | {n_sub} | {wall * 1e3:.1f} ms | {DURATION / wall:.0f} |"
        )
    for n_sub in (default_n_sub(rig), 10):
        timing = Timing(n_sub=n_sub)
        n = 1000
        for kernel in ("exact", "fast"):  # the same doubles: the fast one runs lanes
            for count, duration in ((2, 0.01), (n, DURATION)):  # compile, then time
                t0 = time.perf_counter()
                simulate_batch(
                    rig, ctl, x0=x0, duration=duration, n=count, timing=timing, kernel=kernel
                )
            wall = time.perf_counter() - t0
            samples = n * DURATION / 1e-3
            print(
                f'| `simulate_batch(kernel="{kernel}", parallel=True)`, N = {n:,} | {n_sub} | '
                f"{wall:.2f} s | {samples / wall:.3g} samples/s |"
            )
    print()


def lane_rows(lanes: int = 64, samples: int = 200) -> None:
    """advance_lanes against advance_into: the same rig, states and inputs, per lane-sample."""
    from numba import njit

    from cartseesaw.sim.fast_pneumatic import N_STATES, advance_lanes
    from cartseesaw.sim.model import advance_into, stage_inputs

    @njit
    def scalar(x0, volts, pp, pa, times, values, n):
        nx, m = x0.shape
        x = np.empty(nx)
        work = np.empty((5, nx))
        k1, k2, k3, k4, xs = work[0], work[1], work[2], work[3], work[4]
        u = np.empty(3)
        for ln in range(m):
            for j in range(nx):
                x[j] = x0[j, ln]
            for j in range(3):
                u[j] = volts[j, ln]
            for k in range(n):
                advance_into(x, u, k * 1e-3, 1e-3, 4, pp, pa, times, values, k1, k2, k3, k4, xs, x)
        return x

    @njit
    def lane(x0, w, pp, pa, times, values, work, n):
        x = x0.copy()
        for k in range(n):
            advance_lanes(x, w, k * 1e-3, 1e-3, 4, pp, pa, times, values, False, work)
        return x

    model = build_model(PNEUMATIC)
    times, values = Disturbance().schedule()
    rng = np.random.default_rng(0)
    x0 = np.stack([model.initial_state(np.array([rng.uniform(-0.1, 0.1), 0, 0, 0]))
                   for _ in range(lanes)], axis=1)  # fmt: skip
    volts = np.stack([rng.uniform(4, 6, lanes), rng.uniform(4, 6, lanes), np.full(lanes, 5.0)])
    w = np.stack([stage_inputs(*volts[:, ln], model.pa) for ln in range(lanes)], axis=1)
    work = np.empty((5, N_STATES, lanes))
    args_s = (x0, volts, model.pp, model.pa, times, values)
    args_l = (x0, w, model.pp, model.pa, times, values, work)
    scalar(*args_s, 2)
    lane(*args_l, 2)
    t_s = t_l = math.inf
    for _ in range(REPEATS):  # in turn, so both see the same drift of the machine
        t_s = min(t_s, best_of(lambda: scalar(*args_s, samples), 1))
        t_l = min(t_l, best_of(lambda: lane(*args_l, samples), 1))
    per = lanes * samples
    print(
        f"| pneumatic state-step, n_sub = 4, {lanes} rollouts of one rig | µs per rollout-sample |"
    )
    print("|---|---|")
    print(f"| `advance_into`, one rollout after another | {t_s / per * 1e6:.2f} |")
    print(f"| `advance_lanes`, {lanes} lanes | {t_l / per * 1e6:.2f} ({t_s / t_l:.2f}×) |")
    print()


AB_PROBE = """
import time
from cartseesaw.controllers import make_controller
from cartseesaw.params import PNEUMATIC
from cartseesaw.sim import Timing, simulate
ctl = make_controller("paper-supervisory", PNEUMATIC)
out = []
for n_sub in {n_subs}:
    t = Timing(n_sub=n_sub)
    simulate(PNEUMATIC, ctl, x0=[0.05, 0, 0, 0], duration=0.01, timing=t, engine="compiled")
    best = 1e9
    for _ in range(5):
        t0 = time.perf_counter()
        simulate(PNEUMATIC, ctl, x0=[0.05, 0, 0, 0], duration=10.0, timing=t, engine="compiled")
        best = min(best, time.perf_counter() - t0)
    out.append(best)
if {batch}:
    from cartseesaw.sim.batch import simulate_batch
    for n_sub in {n_subs}[1:]:
        t = Timing(n_sub=n_sub)
        kw = dict(x0=[0.05, 0, 0, 0], timing=t, parallel=True)
        simulate_batch(PNEUMATIC, ctl, duration=0.01, n=2, **kw)
        t0 = time.perf_counter()
        simulate_batch(PNEUMATIC, ctl, duration=10.0, n={batch}, **kw)
        out.append(time.perf_counter() - t0)
print(*out)
"""


COLD_PROBE = """
import time, numpy as np
from cartseesaw.disturbances import Disturbance
from cartseesaw.params import PNEUMATIC
from cartseesaw.sim import build_model
from cartseesaw.sim.model import advance
m = build_model(PNEUMATIC)
x = m.initial_state(np.zeros(4))
times, values = Disturbance().schedule()
t0 = time.perf_counter()
advance(x, np.array([5.0, 5.0, 5.0]), 0.0, 1e-3, 4, m.pp, m.pa, times, values)
print(time.perf_counter() - t0)
"""


def cold_compile(base_src: str) -> None:
    """First call of the compiled state-step with an empty numba cache, here and at SRC."""
    import os
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    here = str(Path(__file__).resolve().parents[1] / "src")
    walls = {}
    for label, src in (("before", base_src), ("after", here)):
        with tempfile.TemporaryDirectory() as cache:
            env = {**os.environ, "PYTHONPATH": src, "NUMBA_CACHE_DIR": cache}
            out = subprocess.run(
                [sys.executable, "-c", COLD_PROBE], env=env, capture_output=True, text=True,
                check=True,
            ).stdout  # fmt: skip
            walls[label] = float(out.split()[-1])
    print("| first `advance` call, pneumatic rig, empty numba cache | before [s] | after [s] |")
    print("|---|---|---|")
    print(f"| compile of the state-step (`advance`, `advance_into`) | {walls['before']:.1f} | "
          f"{walls['after']:.1f} |")  # fmt: skip
    print()


def against(base_src: str, rounds: int = 3, batch: int = 0) -> None:
    """Compiled single rollout here and in another source tree, alternating in subprocesses.

    With ``batch`` > 0, also ``simulate_batch(kernel="exact", parallel=True)`` of that many
    rollouts (10 s each) at the rig's default n_sub and at 10, in the last round only.
    """
    import os
    import subprocess
    import sys
    from pathlib import Path

    n_subs = (1, default_n_sub(PNEUMATIC), 10)
    here = str(Path(__file__).resolve().parents[1] / "src")
    best: dict[str, list[float]] = {"before": [math.inf] * 5, "after": [math.inf] * 5}
    for i in range(rounds):
        for label, src in (("before", base_src), ("after", here)):
            env = {**os.environ, "PYTHONPATH": src}
            code = AB_PROBE.format(n_subs=n_subs, batch=batch if i == rounds - 1 else 0)
            out = subprocess.run(
                [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
            ).stdout.split()
            out += ["inf"] * (5 - len(out))
            best[label] = [min(a, float(b)) for a, b in zip(best[label], out, strict=True)]
    print(
        "| compiled single rollout, pneumatic rig, paper-supervisory, 10 s | before [ms] | "
        "after [ms] | before / after |"
    )
    print("|---|---|---|---|")
    for i, n_sub in enumerate(n_subs):
        b, a = best["before"][i], best["after"][i]
        print(f"| n_sub = {n_sub} | {b * 1e3:.1f} | {a * 1e3:.1f} | {b / a:.2f} |")
    print()
    if batch:
        samples = batch * 10.0 / 1e-3
        print(
            f'| `simulate_batch(kernel="exact", parallel=True)`, pneumatic, N = {batch:,} × 10 s '
            "| before [samples/s] | after [samples/s] | after / before |"
        )
        print("|---|---|---|---|")
        for i, n_sub in enumerate(n_subs[1:]):
            b, a = samples / best["before"][3 + i], samples / best["after"][3 + i]
            print(f"| n_sub = {n_sub} | {b:.3g} | {a:.3g} | {a / b:.2f} |")
        print()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument(
        "--against",
        metavar="SRC",
        help="time the compiled single rollout here and with the package at SRC (a src/ folder), "
        "side by side; only that, plus --rule/--rollout if given",
    )
    ap.add_argument(
        "--batch", type=int, default=0, metavar="N", help="with --against: also a batch of N"
    )
    ap.add_argument(
        "--cold", action="store_true", help="with --against: also the state-step's compile time"
    )
    ap.add_argument("--rule", action="store_true", help="only the n_sub rule's tables")
    ap.add_argument("--rollout", action="store_true", help="only the rollout and batch rows")
    ap.add_argument("--lanes", action="store_true", help="only the state-step over lanes")
    args = ap.parse_args()
    if args.lanes:
        lane_rows()
        return
    if args.against:
        against(args.against, batch=args.batch)
        if args.cold:
            cold_compile(args.against)
        if not (args.rule or args.rollout):
            return
    if args.rule or args.rollout:
        if args.rollout:
            rollout_rows()
        if args.rule:
            rule_tables()
        return
    rollout_rows()
    rule_tables()
    # Warm up (compile) everything first.
    for rig in (PAPER, PNEUMATIC):
        closed_loop(rig, "ideal", 10)
        physics_only(rig, 10, 0.01)
    print(
        "| run (10 s simulated, dt = 1 ms, n_sub = 10) | ideal rig [s] | pneumatic rig [s] | "
        "ratio |"
    )
    print("|---|---|---|---|")
    for label, est in (
        ("closed loop, ideal estimator", "ideal"),
        ("closed loop, Kalman", "kalman"),
    ):
        t_ideal = best_of(lambda est=est: closed_loop(PAPER, est, 10))
        t_pn = best_of(lambda est=est: closed_loop(PNEUMATIC, est, 10))
        print(f"| {label} | {t_ideal:.3f} | {t_pn:.3f} | {t_pn / t_ideal:.2f} |")
    t_ideal = best_of(lambda: physics_only(PAPER, 10))
    t_pn = best_of(lambda: physics_only(PNEUMATIC, 10))
    print(
        f"| physics only (`advance` per sample, scripted input) | {t_ideal:.3f} | {t_pn:.3f} | "
        f"{t_pn / t_ideal:.2f} |"
    )
    physics_compiled(PAPER, 0.01)
    physics_compiled(PNEUMATIC, 0.01)
    t_ideal = best_of(lambda: physics_compiled(PAPER))
    t_pn = best_of(lambda: physics_compiled(PNEUMATIC))
    print(
        f"| compiled RK4 only (one `advance` call, 1e5 sub-steps) | {t_ideal:.4f} | {t_pn:.4f} | "
        f"{t_pn / t_ideal:.2f} |"
    )
    print()
    print(
        "Cost per simulated second, closed loop with the Kalman filter: "
        f"{best_of(lambda: closed_loop(PNEUMATIC, 'kalman', 10)) / DURATION * 1e3:.1f} ms "
        "(pneumatic)."
    )
    print()
    model = build_model(PNEUMATIC)
    duration = 1.0
    ref = open_loop(model, 320, duration)
    print(
        "Sub-step convergence, pneumatic rig, open loop: valve voltages 5 ± sin(2π·2 t) V for "
        "1 s (the spools cross the dead band, the cart reaches 0.9 m/s); reference n_sub = 320."
    )
    print()
    print(
        "| n_sub | sub-step [ms] | max error p_a, p_b [Pa] | max error r [m] | "
        "max error θ [rad] | cost vs n_sub = 10 |"
    )
    print("|---|---|---|---|---|---|")
    rows = []
    lines = []
    for n_sub in (2, 3, 4, 5, 8, 10, 20, 40, 80):
        xs = open_loop(model, n_sub, duration)
        if not np.all(np.isfinite(xs)):
            lines.append((n_sub, None))
            continue
        e_p = np.max(np.abs(xs[:, 4:6] - ref[:, 4:6]))
        e_r = np.max(np.abs(xs[:, 0] - ref[:, 0]))
        e_t = np.max(np.abs(xs[:, 2] - ref[:, 2]))
        cost = best_of(lambda n_sub=n_sub: open_loop(model, n_sub, duration))
        lines.append((n_sub, (e_p, e_r, e_t, cost)))
        rows.append((n_sub, e_p))
    t10 = dict(lines)[10][3]
    for n_sub, row in lines:
        if row is None:
            print(f"| {n_sub} | {1 / n_sub:.3g} | diverges | diverges | diverges | |")
            continue
        e_p, e_r, e_t, cost = row
        print(
            f"| {n_sub} | {1 / n_sub:.3g} | {e_p:.3g} | {e_r:.3g} | {e_t:.3g} | {cost / t10:.2f} |"
        )
    ns = np.array([r[0] for r in rows], dtype=float)
    es = np.array([r[1] for r in rows])
    order = -np.polyfit(np.log(ns), np.log(es), 1)[0]
    print()
    print(f"Observed order (pressure error vs n_sub, fitted over the stable rows): {order:.2f}")


if __name__ == "__main__":
    main()
