"""The compiled engine against its peers, side by side in one run.

Scenario of the single-rollout and batch rows: the ideal rig (Table I), 10 s at 1 ms, start at
r = 0.08 m, target r* = 0, the paper's printed gains as state feedback (``--controller`` picks
another registered compiled controller). The montecarlo rows run the issue #11 floor command
(``cartseesaw montecarlo --n N --duration 10 --vary cart_mass=10% --vary spring_stiffness=5%``,
defaults otherwise) as a whole process, with the breakdown of where its time went. Each row
states its n_sub (RK4 sub-steps per sample) and reports the wall time, state-steps/s (rollouts x
samples / s), the ratio to the python-control recipe and the error against a tight-tolerance
reference (max |r - r_ref| over the run).

Run:  PYTHONPATH=src python3 benchmarks/bench_engine.py [--quick] [--batch-n 100000]
      [--only single,fast] (row groups: peers, single, exact, fast, pneumatic, montecarlo)

Peers are optional (``pip install 'cartseesaw[bench]'``: control, mujoco); a missing one is
reported as such. Gymnasium's CartPoleVectorEnv is a yardstick for RL users, a different plant.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from cartseesaw.controllers.registry import make_controller  # noqa: E402
from cartseesaw.params import PAPER, PNEUMATIC  # noqa: E402
from cartseesaw.plant import CartSeesawPlant  # noqa: E402
from cartseesaw.sim import Timing, simulate  # noqa: E402
from cartseesaw.timing import default_n_sub  # noqa: E402

DT = 1e-3
DURATION = 10.0
N_STEPS = int(round(DURATION / DT))
X0 = np.array([0.08, 0.0, 0.0, 0.0])
GAINS = np.array([6.73, 2.23, -0.38, -0.16])
FLOP_PER_STATE_STEP = 300
"""Rough arithmetic of one sample: 4 evaluations of Eq. (3) (sin, cos, ~40 flop each), the RK4
combination, the controller and the streaming metrics."""


def best_of(fn, repeats):
    times = []
    out = None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def feedback(x):
    return float(-(GAINS @ x))


# --------------------------------------------------------------------------------------------
def reference_trajectory(plant):
    """Tight-tolerance reference: DOP853 at rtol 1e-12 per sample interval, the same ZOH law."""
    from scipy.integrate import solve_ivp

    xs = np.empty((N_STEPS + 1, 4))
    x = X0.copy()
    xs[0] = x
    for k in range(N_STEPS):
        u = feedback(x)
        sol = solve_ivp(
            lambda t, y, u=u: plant.rhs(t, y, u), (k * DT, (k + 1) * DT), x, method="DOP853",
            rtol=1e-12, atol=1e-15,
        )  # fmt: skip
        x = sol.y[:, -1]
        xs[k + 1] = x
    return xs


def run_python_control(plant):
    import control as ct

    def rk4(t, x, u, params):
        f = lambda tt, xx: plant.rhs(tt, xx, u[0])  # noqa: E731
        k1 = f(t, x)
        k2 = f(t + DT / 2, x + DT / 2 * k1)
        k3 = f(t + DT / 2, x + DT / 2 * k2)
        k4 = f(t + DT, x + DT * k3)
        return x + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    names = ["r", "r_dot", "theta", "theta_dot"]
    plant_sys = ct.nlsys(
        rk4, lambda t, x, u, params: x, inputs=["u"], outputs=names, states=names, dt=DT,
        name="plant",
    )  # fmt: skip
    ctl = ct.nlsys(
        None, lambda t, x, u, params: [-(GAINS @ (u[:4] - [u[4], 0, 0, 0]))],
        inputs=[*names, "r_ref"], outputs=["u"], dt=DT, name="controller",
    )  # fmt: skip
    loop = ct.interconnect(
        [plant_sys, ctl], inputs=["r_ref"], outputs=names, name="loop",
    )  # fmt: skip
    time_grid = np.arange(N_STEPS + 1) * DT
    resp = ct.input_output_response(loop, time_grid, 0.0, X0)
    return np.asarray(resp.outputs).T


def run_solve_ivp(plant):
    from scipy.integrate import solve_ivp

    xs = np.empty((N_STEPS + 1, 4))
    x = X0.copy()
    xs[0] = x
    for k in range(N_STEPS):
        u = feedback(x)
        sol = solve_ivp(
            lambda t, y, u=u: plant.rhs(t, y, u), (k * DT, (k + 1) * DT), x, rtol=1e-8, atol=1e-10
        )
        x = sol.y[:, -1]
        xs[k + 1] = x
    return xs


MJCF = """
<mujoco model="cart-seesaw">
  <option timestep="{dt}" integrator="RK4" gravity="0 0 -{g}"/>
  <worldbody>
    <body name="seesaw">
      <joint name="theta" type="hinge" axis="0 -1 0" stiffness="{k}" damping="0"/>
      <inertial pos="0 0 0" mass="{ms}" diaginertia="{jj} {jj} {jj}"/>
      <body name="cart">
        <joint name="r" type="slide" axis="1 0 0"/>
        <inertial pos="0 0 0" mass="{m}" diaginertia="1e-12 1e-12 1e-12"/>
      </body>
    </body>
  </worldbody>
  <actuator><motor joint="r" gear="1"/></actuator>
</mujoco>
"""


def mujoco_model():
    import mujoco

    p = PAPER.seesaw
    xml = MJCF.format(
        dt=DT, g=p.gravity, k=p.spring_stiffness, ms=p.seesaw_mass, jj=p.seesaw_inertia,
        m=p.cart_mass,
    )  # fmt: skip
    return mujoco, mujoco.MjModel.from_xml_string(xml)


def run_mujoco_step():
    mujoco, model = mujoco_model()
    data = mujoco.MjData(model)
    data.qpos[:] = [0.0, X0[0]]
    xs = np.empty((N_STEPS + 1, 4))
    for k in range(N_STEPS + 1):
        x = np.array([data.qpos[1], data.qvel[1], data.qpos[0], data.qvel[0]])
        xs[k] = x
        if k == N_STEPS:
            break
        data.ctrl[0] = feedback(x)
        mujoco.mj_step(model, data)
    return xs


def run_mujoco_rollout(n_batch, n_threads):
    """Open-loop rollout (mujoco.rollout takes precomputed controls; it cannot close a loop)."""
    import mujoco.rollout

    mujoco, model = mujoco_model()
    datas = [mujoco.MjData(model) for _ in range(n_threads)]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    d = mujoco.MjData(model)
    d.qpos[:] = [0.0, X0[0]]
    state0 = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, d, state0, spec)
    initial = np.tile(state0, (n_batch, 1))
    control = np.zeros((n_batch, N_STEPS, model.nu))
    t = time.perf_counter()
    mujoco.rollout.rollout(model, datas, initial, control)
    return time.perf_counter() - t


def run_gym_cartpole(num_envs, steps):
    import gymnasium as gym

    envs = gym.make_vec("CartPole-v1", num_envs=num_envs, vectorization_mode="vector_entry_point")
    envs.reset(seed=0)
    actions = np.zeros(num_envs, dtype=np.int64)
    t = time.perf_counter()
    for i in range(steps):
        actions[:] = i % 2
        envs.step(actions)
    wall = time.perf_counter() - t
    envs.close()
    return wall


# --------------------------------------------------------------------------------------------
SUBPROCESS = textwrap.dedent(
    """
    import json, resource, sys, time
    t0 = time.perf_counter()
    from cartseesaw.controllers.registry import make_controller
    from cartseesaw.params import PAPER
    from cartseesaw.sim import Timing
    from cartseesaw.sim.batch import simulate_batch
    t_import = time.perf_counter() - t0
    n, duration, name = int(sys.argv[1]), float(sys.argv[2]), sys.argv[3]
    ctl = make_controller(name, PAPER, json.loads(sys.argv[4]))
    kernel = sys.argv[5]
    t = time.perf_counter()
    simulate_batch(PAPER, ctl, x0=[0.08, 0, 0, 0], duration=0.01, n=2, timing=Timing(n_sub=1),
                   kernel=kernel)
    t_first = time.perf_counter() - t
    t = time.perf_counter()
    cpu0 = resource.getrusage(resource.RUSAGE_SELF)
    res = simulate_batch(PAPER, ctl, x0=[0.08, 0, 0, 0], duration=duration, n=n,
                         timing=Timing(n_sub=1), kernel=kernel)
    wall = time.perf_counter() - t
    cpu1 = resource.getrusage(resource.RUSAGE_SELF)
    cpu = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)
    print(json.dumps({"import": t_import, "first_call": t_first, "wall": wall, "cpu": cpu,
                      "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                      "settled": float(res.metrics["settled"].mean()),
                      "iae_r": float(res.metrics["iae_r"][0]),
                      "max_abs_error_r": float(res.metrics["max_abs_error_r"][0])}))
    """
)


def batch_subprocess(n, duration, name, settings, cache_dir, kernel="exact"):
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "NUMBA_CACHE_DIR": cache_dir}
    out = subprocess.run(
        [sys.executable, "-c", SUBPROCESS, str(n), str(duration), name, json.dumps(settings),
         kernel],
        capture_output=True, text=True, env=env, check=True,
    )  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


MC_DRIVER = textwrap.dedent(
    """
    import contextlib, io, json, sys, time
    T0 = time.perf_counter()
    import numba.core.dispatcher as nd
    import cartseesaw.cli as cli
    import cartseesaw.controllers.registry as registry
    import cartseesaw.params as params
    import cartseesaw.sim.batch as batch
    import cartseesaw.sim.model as model
    import cartseesaw.sweep.montecarlo as mc
    import cartseesaw.sweep.report as report
    import cartseesaw.sweep.tasks as tasks
    acc = dict(import_s=time.perf_counter() - T0, numba_load_s=0.0, rigs_s=0.0, design_s=0.0,
               batch_s=0.0, kernel_s=0.0, chunks_s=0.0, write_s=0.0)
    n_sub = set()

    def timed(key, fn, net=False):
        def wrapper(*a, **k):
            t, c = time.perf_counter(), acc["numba_load_s"]
            try:
                return fn(*a, **k)
            finally:
                acc[key] += time.perf_counter() - t - ((acc["numba_load_s"] - c) if net else 0)
        return wrapper

    nd.Dispatcher._compile_for_args = timed("numba_load_s", nd.Dispatcher._compile_for_args)
    params.with_overrides = timed("rigs_s", params.with_overrides)
    model.build_model = timed("rigs_s", model.build_model)
    registry.make_controller = timed("design_s", registry.make_controller)
    batch.batch_fast = timed("kernel_s", batch.batch_fast, net=True)
    batch.batch_pneumatic = timed("kernel_s", batch.batch_pneumatic, net=True)
    batch.batch = timed("kernel_s", batch.batch, net=True)
    simulate_batch = batch.simulate_batch

    def recording(*a, **k):
        n_sub.add(k["timing"].n_sub)
        return simulate_batch(*a, **k)

    batch.simulate_batch = timed("batch_s", recording, net=True)
    run_montecarlo = mc.run_montecarlo

    def planned(plan, *a, **k):  # the n_sub of the plan, also when the chunks run in workers
        n_sub.add(plan.scenario.timing.n_sub)
        return run_montecarlo(plan, *a, **k)

    mc.run_montecarlo = planned
    # in process only: a process pool pickles run_chunk, which must stay the module's own
    tasks.run_chunk_threaded = timed("chunks_s", tasks.run_chunk_threaded, net=True)
    mc.write_table = timed("write_s", mc.write_table)
    report.montecarlo_report = timed("write_s", report.montecarlo_report)
    out = io.StringIO()
    t = time.perf_counter()
    with contextlib.redirect_stdout(out):
        code = cli.main(["montecarlo", *sys.argv[1:], "--json"])
    acc["run_s"] = time.perf_counter() - t
    summary = json.loads(out.getvalue())
    print(json.dumps({**acc, "code": code, "n_sub": sorted(n_sub), "kernel": summary["kernel"],
                      "executor": summary["executor"], "driver_s": time.perf_counter() - T0}))
    """
)
MC_ARGS = ["--duration", "10", "--vary", "cart_mass=10%", "--vary", "spring_stiffness=5%"]
"""The floor command of issue #11: ``cartseesaw montecarlo --n N`` plus these, defaults else."""


def montecarlo_subprocess(extra):
    """One whole ``cartseesaw montecarlo`` process, timed outside, with its breakdown inside."""
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    t = time.perf_counter()
    out = subprocess.run(
        [sys.executable, "-c", MC_DRIVER, *MC_ARGS, *extra], capture_output=True, text=True,
        env=env, check=True,
    )  # fmt: skip
    info = json.loads(out.stdout.strip().splitlines()[-1])
    info["process_s"] = time.perf_counter() - t
    return info


def breakdown(b):
    """The breakdown of a montecarlo process as one line (seconds)."""
    chunks = b["chunks_s"]
    if not chunks:  # the chunks ran in worker processes, out of the driver's sight
        parts = [
            ("interpreter start", b["process_s"] - b["driver_s"]),
            ("imports", b["import_s"]),
            (
                "worker start, their cache loads and the chunks",
                b["run_s"] - b["write_s"] - b["numba_load_s"],
            ),
            ("numba cache load in the driver", b["numba_load_s"]),
            ("writing results", b["write_s"]),
        ]
        return "; ".join(f"{name} {value:.2f}" for name, value in parts)
    other_chunk = chunks - b["batch_s"] - b["rigs_s"] - b["design_s"]
    parts = [
        ("interpreter start", b["process_s"] - b["driver_s"]),
        ("imports", b["import_s"]),
        ("numba cache load", b["numba_load_s"]),
        ("rig models", b["rigs_s"]),
        ("controller design", b["design_s"]),
        ("simulate_batch tables and packing", b["batch_s"] - b["kernel_s"]),
        ("kernel", b["kernel_s"]),
        ("rest of the chunks", other_chunk),
        ("writing results", b["write_s"]),
        (
            "rest (draws, summary, chunk files)",
            b["run_s"] - chunks - b["write_s"] - b["numba_load_s"],
        ),
    ]
    return "; ".join(f"{name} {value:.2f}" for name, value in parts)


def flops_per_second():
    """Sustained double-precision rate of this machine: a 2048 x 2048 matrix product (BLAS)."""
    a = np.random.default_rng(0).random((2048, 2048))
    a @ a
    best = math.inf
    for _ in range(3):
        t = time.perf_counter()
        a @ a
        best = min(best, time.perf_counter() - t)
    return 2.0 * 2048**3 / best


def pneumatic_rows(repeats):
    """The same scenario on the pneumatic rig (adapter, valves, chambers, friction, ADC)."""
    from cartseesaw.params import preset
    from cartseesaw.sim.batch import simulate_batch

    rig = preset("pneumatic")
    ctl = make_controller("paper-supervisory", rig)
    timing = Timing(dt=DT, n_sub=PNEUMATIC_N_SUB)
    rows = []
    simulate(rig, ctl, x0=X0, duration=0.01, timing=timing)  # compile or load its kernels
    wall, _ = best_of(lambda: simulate(rig, ctl, x0=X0, duration=DURATION, timing=timing), 1)
    rows.append(("pneumatic rig: interpreted simulate()", wall, 1))
    simulate(rig, ctl, x0=X0, duration=0.01, timing=timing, engine="compiled")
    wall, _ = best_of(
        lambda: simulate(rig, ctl, x0=X0, duration=DURATION, timing=timing, engine="compiled"),
        repeats,
    )
    rows.append(("pneumatic rig: simulate(engine='compiled')", wall, 1))
    n = 1000
    simulate_batch(rig, ctl, x0=X0, duration=0.01, n=2, timing=timing)
    t = time.perf_counter()
    res = simulate_batch(rig, ctl, x0=X0, duration=DURATION, n=n, timing=timing)
    rows.append(
        (f"pneumatic rig: simulate_batch, N = {n:,} ({res.info['kernel']} kernel)",
         time.perf_counter() - t, n)
    )  # fmt: skip
    return rows


SECTIONS = ("peers", "single", "exact", "fast", "pneumatic", "montecarlo")
"""Row groups of the table (``--only``)."""
PNEUMATIC_N_SUB = default_n_sub(PNEUMATIC)
"""RK4 sub-steps per sample of the pneumatic rows: the preset's default (docs/pneumatic.md)."""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    ap.add_argument("--batch-n", type=int, default=100_000, help="rollouts of the fast batch")
    ap.add_argument("--exact-n", type=int, default=10_000, help="rollouts of the exact batch")
    ap.add_argument("--mc-n", type=int, default=20_000, help="rollouts of the montecarlo rows")
    ap.add_argument("--mc-pneumatic-n", type=int, default=2_000)
    ap.add_argument(
        "--no-legacy",
        action="store_true",
        help="skip the montecarlo row on worker processes and the exact kernel",
    )
    ap.add_argument("--controller", default="state-feedback")
    ap.add_argument("--json", metavar="FILE")
    ap.add_argument(
        "--only",
        metavar="ROWS",
        help=f"comma-separated subset of {','.join(SECTIONS)} (python-control always runs)",
    )
    args = ap.parse_args()
    only = set(args.only.split(",")) if args.only else set(SECTIONS)
    if only - set(SECTIONS):
        ap.error(f"--only: unknown {','.join(sorted(only - set(SECTIONS)))}")
    repeats = 1 if args.quick else 3
    batch_n = args.batch_n
    settings = {"gains": GAINS.tolist()} if args.controller == "state-feedback" else {}
    ctl = make_controller(args.controller, PAPER, settings)
    plant = CartSeesawPlant(PAPER.seesaw)
    timing = Timing(dt=DT, n_sub=1)
    rows = []

    print("reference (DOP853, rtol 1e-12) ...", flush=True)
    ref = reference_trajectory(plant)

    def err(xs):
        return float(np.max(np.abs(xs[:, 0] - ref[:, 0])))

    def add(name, wall, rollouts, xs=None, note="", n_sub=1):
        rows.append(
            {
                "approach": name,
                "n_sub": n_sub,
                "wall_s": wall,
                "state_steps_per_s": rollouts * N_STEPS / wall,
                "max_err_r_m": err(xs) if xs is not None else math.nan,
                "note": note,
            }
        )
        print(f"  {name}: {wall:.4g} s", flush=True)

    print("peers ...", flush=True)
    try:
        import control  # noqa: F401  # imported before the clock: the recipe, not the import, is timed

        wall, xs = best_of(lambda: run_python_control(plant), 2)  # the second call is warm
        add("python-control sampled-data recipe (nlsys RK4 + discrete controller)", wall, 1, xs,
            n_sub="1 (its RK4 step)")  # fmt: skip
    except ImportError:
        rows.append({"approach": "python-control", "note": "not installed"})
    peers(only, repeats, plant, rows, add)

    print("cartseesaw ...", flush=True)
    if "single" in only:
        single_rows(ctl, timing, repeats, add)
    exact_n = args.exact_n
    cold = warm = cold_fast = fast = None
    with tempfile.TemporaryDirectory() as cache:
        if "exact" in only:
            cold = batch_subprocess(2, 0.01, args.controller, settings, cache, "exact")
            warm = batch_subprocess(exact_n, DURATION, args.controller, settings, cache, "exact")
        if "fast" in only:
            cold_fast = batch_subprocess(2, 0.01, args.controller, settings, cache, "fast")
            fast = batch_subprocess(batch_n, DURATION, args.controller, settings, cache, "fast")
    # iae_r of the tight reference, by the streaming metrics' rule (samples 0..n-1 times dt)
    iae_ref = float(np.sum(np.abs(ref[:-1, 0])) * DT)
    batch_row = fast_row = None
    for label, w, count in (("kernel='exact'", warm, exact_n), ("kernel='fast'", fast, batch_n)):
        if w is None:
            continue
        add(f"cartseesaw simulate_batch({label}), N = {count:,} (prange, {os.cpu_count()} cores)",
            w["wall"], count, None,
            f"peak RSS {w['maxrss_mb']:.0f} MB; |iae_r - reference| = "
            f"{abs(w['iae_r'] - iae_ref):.1e} m s")  # fmt: skip
        if w is warm:
            batch_row = rows[-1]
        else:
            fast_row = rows[-1]
    if "pneumatic" in only:
        print("pneumatic rig ...", flush=True)
        for name, wall, count in pneumatic_rows(repeats):
            add(name, wall, count, None, "no python-control peer", n_sub=PNEUMATIC_N_SUB)
    mc_runs = []
    if "montecarlo" in only:
        print("cartseesaw montecarlo, whole process ...", flush=True)
        mc_runs.append(("paper rig (defaults)", args.mc_n, []))
        if default_n_sub(PAPER) != 1:
            mc_runs.append(("paper rig, --n-sub 1", args.mc_n, ["--n-sub", "1"]))
        if not args.no_legacy:
            mc_runs.append(("paper rig, --workers 2 --kernel exact (the previous default)",
                            args.mc_n, ["--workers", "2", "--kernel", "exact"]))  # fmt: skip
        mc_runs.append(("--rig pneumatic", args.mc_pneumatic_n, ["--rig", "pneumatic"]))
    mc_info = []
    for label, n, extra in mc_runs:
        # The rows are a user's warm-cache run: one small study first compiles what the command
        # needs into the package's cache (after an edit or an upgrade the cache is empty).
        montecarlo_subprocess(["--n", "64", "--duration", "0.1", *extra])
        b = montecarlo_subprocess(["--n", str(n), *extra])
        mc_info.append(b)
        add(f"cartseesaw montecarlo --n {n:,} {label}, whole process ({b['executor']}, "
            f"{b['kernel']} kernel)", b["process_s"], n, None,
            "breakdown [s]: " + breakdown(b), n_sub=", ".join(map(str, b["n_sub"])))  # fmt: skip
    report(args, rows, mc_runs, mc_info, (batch_row, fast_row), (cold, warm, cold_fast, fast))


def peers(only, repeats, plant, rows, add):
    """The rows of the other simulators (python-control runs in main, always)."""
    if "peers" not in only:
        return
    wall, xs = best_of(lambda: run_solve_ivp(plant), 1)
    add("scipy solve_ivp ZOH loop (RK45, rtol 1e-8)", wall, 1, xs, n_sub="adaptive")
    try:
        wall, xs = best_of(run_mujoco_step, repeats)
        add("MuJoCo mj_step + Python controller (RK4)", wall, 1, xs, n_sub="1 (timestep = dt)")
        n_mj = 200
        wall = min(run_mujoco_rollout(n_mj, os.cpu_count() or 1) for _ in range(repeats))
        add(f"MuJoCo rollout, N = {n_mj}, open loop (no feedback possible)", wall, n_mj,
            n_sub="1 (timestep = dt)")  # fmt: skip
    except ImportError:
        rows.append({"approach": "MuJoCo", "note": "not installed (pip install mujoco)"})
    n_gym, gym_steps = 1000, 1000
    wall = min(run_gym_cartpole(n_gym, gym_steps) for _ in range(repeats))
    rows.append(
        {
            "approach": f"Gymnasium CartPoleVectorEnv, {n_gym} envs (another plant)",
            "n_sub": "n/a (Euler, 20 ms)",
            "wall_s": wall,
            "state_steps_per_s": n_gym * gym_steps / wall,
            "max_err_r_m": math.nan,
            "note": "yardstick only",
        }
    )


def single_rows(ctl, timing, repeats, add):
    """The single-rollout rows: the interpreted and the compiled engine."""
    simulate(PAPER, ctl, x0=X0, duration=0.01, timing=timing)  # compile or load its kernels
    wall, res = best_of(lambda: simulate(PAPER, ctl, x0=X0, duration=DURATION, timing=timing),
                        repeats)  # fmt: skip
    add("cartseesaw interpreted simulate()", wall, 1, res.states)
    simulate(PAPER, ctl, x0=X0, duration=0.01, timing=timing, engine="compiled")
    wall, res = best_of(
        lambda: simulate(PAPER, ctl, x0=X0, duration=DURATION, timing=timing, engine="compiled"),
        max(repeats, 5) * 4,  # ~1.5 ms a run: the best of 20 sees past the load
    )
    add("cartseesaw simulate(engine='compiled'), one rollout", wall, 1, res.states)


def report(args, rows, mc_runs, mc_info, batch_rows, runs):
    """Print the table and the summary lines (and write --json)."""
    batch_row, fast_row = batch_rows
    cold, warm, cold_fast, fast = runs
    batch_n, exact_n = args.batch_n, args.exact_n
    base = next((r["wall_s"] for r in rows if r["approach"].startswith("python-control")), None)
    flops = flops_per_second()
    limit = flops / FLOP_PER_STATE_STEP
    batch_rate = batch_row["state_steps_per_s"] if batch_row else math.nan
    single = next((r for r in rows if "engine='compiled'" in r["approach"]), None)
    load = os.getloadavg()
    lines = [
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}; shared with other engineers while measured "
        f"(load average at the end {load[0]:.2f}, {load[1]:.2f}, {load[2]:.2f}).",
        "",
        "| approach | n_sub | wall [s] | state-steps/s | vs python-control | max abs r error vs "
        "reference [m] | note |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if "wall_s" not in r:
            lines.append(f"| {r['approach']} | | | | | | {r['note']} |")
            continue
        ratio = f"{r['state_steps_per_s'] / (N_STEPS / base):,.4g}x" if base else ""
        e = "" if math.isnan(r["max_err_r_m"]) else f"{r['max_err_r_m']:.2e}"
        lines.append(
            f"| {r['approach']} | {r['n_sub']} | {r['wall_s']:.4g} | {r['state_steps_per_s']:.3g} "
            f"| {ratio} | {e} | {r['note']} |"
        )
    lines += [
        "",
        "The ratio compares throughput (state-steps/s, one state-step = one 1 ms sample of one "
        "rollout, whatever n_sub is) with the python-control recipe's.",
    ]
    if base and single:
        lines.append(
            f"- compiled single rollout vs python-control: {base / single['wall_s']:,.0f}x "
            f"({single['wall_s'] * 1e3:.3g} ms; floor >= 2,000x)"
        )
    if warm:
        lines += [
            f"- exact batch: {batch_rate:.3g} state-steps/s of wall time; "
            f"{exact_n * N_STEPS / warm['cpu']:.3g} state-steps per CPU-second; peak RSS "
            f"{warm['maxrss_mb']:.0f} MB",
            f"- first call with an empty numba cache: {cold['first_call']:.2f} s (compile); "
            f"cached start in a new process: {warm['first_call']:.3f} s for the first call "
            f"after {warm['import']:.2f} s of imports",
        ]
    if fast:
        lines.append(
            f"- fast batch, N = {batch_n:,}: {fast_row['state_steps_per_s']:.3g} state-steps/s "
            f"of wall time (floor >= 8e7), {batch_n * N_STEPS / fast['cpu']:.3g} per "
            f"CPU-second ({2 * batch_n * N_STEPS / fast['cpu']:.3g}/s on 2 free cores), "
            f"{fast_row['state_steps_per_s'] / batch_rate:.2f}x the exact kernel; peak RSS "
            f"{fast['maxrss_mb']:.0f} MB; compile {cold_fast['first_call']:.2f} s, cached "
            f"start {fast['first_call']:.3f} s"
        )
    for (label, n, _), b in zip(mc_runs, mc_info, strict=True):
        lines.append(
            f"- montecarlo --n {n:,} {label}: {n * N_STEPS / b['process_s']:.3g} samples/s "
            f"over the whole process ({b['process_s']:.1f} s)"
        )
    fast_rate = fast_row["state_steps_per_s"] if fast_row else math.nan
    lines.append(
        f"- arithmetic limit: {flops:.3g} flop/s measured (BLAS dgemm, all cores) / "
        f"{FLOP_PER_STATE_STEP} flop per state-step = {limit:.3g} state-steps/s; the exact batch "
        f"runs at {batch_rate / limit * 100:.1f} % of it, the fast one at "
        f"{fast_rate / limit * 100:.1f} %"
    )
    text = "\n".join(lines)
    print()
    print(text)
    if args.json:
        Path(args.json).write_text(
            json.dumps({"rows": rows, "cold": cold, "warm": warm, "fast": fast,
                        "montecarlo": mc_info}, indent=2)
        )  # fmt: skip


if __name__ == "__main__":
    main()
