"""Throughput of the Gymnasium environments against Gymnasium's own ``CartPoleVectorEnv``, one run.

Side by side, at the same N and with the same step loop (a constant action, autoreset on):

- ``CartPoleVectorEnv`` (NumPy, Euler at 20 ms, one evaluation of its equations per env-step),
  timed first and again last (the machine's drift shows in the two);
- ``cartseesaw/CartSeesaw-v0`` through ``gymnasium.make_vec(..., "vector_entry_point")`` at its
  defaults (1 ms samples, the lane kernel, one thread) with ``n_sub = 1`` (the ideal rig's
  converged sub-step count, docs/batch.md) and with ``n_sub = 10``; then the same in numba's
  threads (on a loaded machine the parallel loop can lose to one thread); then
  ``kernel="exact"`` (the engine's sample, equal to ``simulate``), and the ``estimate``
  observation (the lane kernel measures per environment);
- ``cartseesaw/CartSeesawPneumatic-v0`` at its defaults (13 states, valves, adapter, noise; the
  lane path of ``envs/kernel_pneumatic.py``);
- one step of the single env (``CartSeesawEnv.step``, unwrapped and as ``gymnasium.make`` wraps
  it); its Python overhead is that time minus the compiled work of one env-step, measured as the
  same (default) kernel's time per env in one thread over N envs (the lanes vectorise there, so
  this overstates the overhead a little).

Each row is the best of three timed windows (the machine is shared: the best is the least
disturbed). The floor's ratio is then measured once more with CartPole's windows and the default
ideal env's taken in turn (6 each), so both see the same drift of the machine.

    PYTHONPATH=src python3 benchmarks/bench_gym.py            # N = 4096
    PYTHONPATH=src python3 benchmarks/bench_gym.py --n 1024 --seconds 2
    NUMBA_THREADING_LAYER=workqueue PYTHONPATH=src python3 benchmarks/bench_gym.py
    PYTHONPATH=src python3 benchmarks/bench_gym.py --pneumatic   # the pneumatic rows only

``--pneumatic`` times only ``CartSeesawPneumatic-v0`` (numba's threads and one thread; its default
lane path, then ``kernel="exact"``, the per-env path) next to CartPole, and the per-sample cost
of ``simulate(PNEUMATIC, ...)`` on the compiled engine at the same n_sub, so the env's per-step
cost can be read against the engine's per-sample cost. Point ``PYTHONPATH`` at another tree's
``src`` to time that tree with the same script.

On a machine whose cores other jobs share, OpenMP's spinning worker threads (numba's default
``omp`` layer) lose much of the parallel gain; ``workqueue`` or ``OMP_WAIT_POLICY=passive`` keep it.

Prints one table (env-steps per second, ratios to CartPole) and the load (``os.getloadavg``).
"""

from __future__ import annotations

import argparse
import os
import time

import gymnasium as gym
import numpy as np
from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv

import cartseesaw.envs  # noqa: F401  (registers the ids)
from cartseesaw.envs import CartSeesawEnv


def rate(env, actions: np.ndarray, seconds: float) -> float:
    """Env-steps per second of ``env.step(actions)``: the best of 3 windows of ``seconds``/3."""
    env.reset(seed=0)
    for _ in range(3):
        env.step(actions)
    best = 0.0
    for _ in range(3):
        steps = 0
        start = time.perf_counter()
        while time.perf_counter() - start < seconds / 3:
            for _ in range(10):
                env.step(actions)
            steps += 10
        best = max(best, steps * env.num_envs / (time.perf_counter() - start))
    return best


def interleaved(pairs, seconds: float, rounds: int = 6) -> list[float]:
    """Env-steps per second of each ``(env, actions)``, windows taken in turn ``rounds`` times.

    Each env's best window of ``seconds / rounds``: the envs share every stretch of the machine's
    drift, so their ratio is fairer than that of rows timed one after the other.
    """
    for env, actions in pairs:
        env.reset(seed=0)
        for _ in range(3):
            env.step(actions)
    best = [0.0] * len(pairs)
    for _ in range(rounds):
        for j, (env, actions) in enumerate(pairs):
            steps = 0
            start = time.perf_counter()
            while time.perf_counter() - start < seconds / rounds:
                for _ in range(10):
                    env.step(actions)
                steps += 10
            best[j] = max(best[j], steps * env.num_envs / (time.perf_counter() - start))
    return best


def single_step_us(env, seconds: float) -> float:
    """Microseconds per ``env.step`` of a single env (episodes long enough not to end)."""
    env.reset(seed=0)
    a = np.zeros(env.action_space.shape)
    for _ in range(100):
        env.step(a)
    n = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        for _ in range(1000):
            env.step(a)
        n += 1000
    return (time.perf_counter() - start) / n * 1e6


def kernel_ns_per_env(n: int, seconds: float) -> float:
    """The compiled work of one env-step [ns]: the default kernel in one thread over ``n`` envs."""
    venv = gym.make_vec("cartseesaw/CartSeesaw-v0", num_envs=n, threads=False,
                        vectorization_mode="vector_entry_point", duration=1e4)  # fmt: skip
    core = venv.unwrapped._core
    venv.reset(seed=0)
    a = np.zeros((n, 1))
    core.step(a)
    steps = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        core.step(a)
        steps += 1
    return (time.perf_counter() - start) / (steps * n) * 1e9


def simulate_us_per_sample(repeats: int = 5) -> float:
    """Microseconds per sample of ``simulate(PNEUMATIC, ...)``, compiled engine, 10 s, best of 5."""
    from cartseesaw.controllers import make_controller
    from cartseesaw.params import PNEUMATIC
    from cartseesaw.sim import Timing, simulate

    ctl = make_controller("paper-supervisory", PNEUMATIC)
    timing = Timing().for_rig(PNEUMATIC)
    kw = dict(x0=[0.05, 0.0, 0.0, 0.0], timing=timing, engine="compiled")
    simulate(PNEUMATIC, ctl, duration=0.01, **kw)
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        simulate(PNEUMATIC, ctl, duration=10.0, **kw)
        best = min(best, time.perf_counter() - start)
    return best / 10_000 * 1e6


def pneumatic_rows(n: int, sec: float) -> None:
    """The pneumatic env (threads, one thread) and simulate()'s per-sample cost, one table."""
    print(
        f"N = {n}, {sec:g} s per row, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f} (1 min)"
    )
    cartpole = CartPoleVectorEnv(num_envs=n, max_episode_steps=500)
    base = rate(cartpole, np.ones(n, dtype=np.int64), sec)
    rows = [("CartPoleVectorEnv (gymnasium, Euler 20 ms)", base)]
    variants = (
        ("threads (default)", {}),
        ("one thread", {"threads": False}),
        ("kernel = exact, threads", {"kernel": "exact"}),
        ("kernel = exact, one thread", {"kernel": "exact", "threads": False}),
    )
    for label, kw in variants:
        env = gym.make_vec("cartseesaw/CartSeesawPneumatic-v0", num_envs=n, duration=1e3,
                           vectorization_mode="vector_entry_point", **kw)  # fmt: skip
        rows.append((f"CartSeesawPneumatic-v0, {label}", rate(env, np.zeros((n, 1)), sec)))
    print(f"{'vector env':60s} {'env-steps/s':>12s} {'us/env-step':>12s}")
    for name, value in rows:
        print(f"{name:60s} {value:12.3e} {1e6 / value:12.2f}")
    per_sample = simulate_us_per_sample()
    print(f"{'simulate(PNEUMATIC), compiled, 10 s: per sample':60s} {1e6 / per_sample:12.3e} "
          f"{per_sample:12.2f}")  # fmt: skip
    # the lane path against the per-env path, one thread and threads, windows in turn
    envs = [gym.make_vec("cartseesaw/CartSeesawPneumatic-v0", num_envs=n, duration=1e3,
                         vectorization_mode="vector_entry_point", **kw)
            for _, kw in variants]  # fmt: skip
    got = interleaved([(env, np.zeros((n, 1))) for env in envs], 2 * sec)
    print("windows in turn, lane path / exact: "
          f"threads {got[0]:.3e} / {got[2]:.3e} = {got[0] / got[2]:.2f}, "
          f"one thread {got[1]:.3e} / {got[3]:.3e} = {got[1] / got[3]:.2f}")  # fmt: skip
    print(f"load at the end {os.getloadavg()[0]:.2f} (1 min)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=4096, help="environments per vector env")
    parser.add_argument("--seconds", type=float, default=3.0, help="seconds per measurement")
    parser.add_argument("--pneumatic", action="store_true", help="only the pneumatic rows")
    args = parser.parse_args()
    n, sec = args.n, args.seconds
    if args.pneumatic:
        pneumatic_rows(n, sec)
        return
    load = os.getloadavg()
    import numba

    print(f"N = {n}, {sec:g} s per row, {os.cpu_count()} CPUs, load {load[0]:.2f} (1 min)")

    rows = []
    cartpole = CartPoleVectorEnv(num_envs=n, max_episode_steps=500)
    push = np.ones(n, dtype=np.int64)
    base = rate(cartpole, push, sec)
    rows.append(("CartPoleVectorEnv (gymnasium, Euler 20 ms)", base))

    def ours(env_id: str, **kw):
        env = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kw)
        return rate(env, np.zeros((n, 1)), sec)

    ideal = "cartseesaw/CartSeesaw-v0"
    rows.append(("CartSeesaw-v0 (default: lane kernel, 1 thread), n_sub = 1", ours(ideal, n_sub=1)))
    rows.append(("CartSeesaw-v0 (default), n_sub = 10", ours(ideal, n_sub=10)))
    rows.append(("CartSeesaw-v0 (threads), n_sub = 1", ours(ideal, n_sub=1, threads=True)))
    rows.append(("CartSeesaw-v0 (threads), n_sub = 10", ours(ideal, n_sub=10, threads=True)))
    rows.append(("CartSeesaw-v0 (kernel = exact, threads), n_sub = 1",
                 ours(ideal, n_sub=1, kernel="exact")))  # fmt: skip
    rows.append(("CartSeesaw-v0 (kernel = exact, 1 thread), n_sub = 1",
                 ours(ideal, n_sub=1, kernel="exact", threads=False)))  # fmt: skip
    rows.append(("CartSeesaw-v0 (observation = estimate), n_sub = 1",
                 ours(ideal, n_sub=1, observation="estimate")))  # fmt: skip
    rows.append(
        ("CartSeesawPneumatic-v0 (1 ms, the rig's n_sub, default)",
         ours("cartseesaw/CartSeesawPneumatic-v0", duration=1e3))
    )  # fmt: skip
    rows.append(("CartPoleVectorEnv again (the machine's drift)", rate(cartpole, push, sec)))
    print(f"numba threading layer: {numba.threading_layer()}")
    print(f"{'vector env':60s} {'env-steps/s':>12s} {'/ CartPole':>10s}")
    for name, value in rows:
        print(f"{name:60s} {value:12.3e} {value / base:10.3f}")

    # the floor: the default ideal vector env against CartPole, windows in turn
    ideal_env = gym.make_vec(ideal, num_envs=n, vectorization_mode="vector_entry_point", n_sub=1)
    cp, mine = interleaved([(cartpole, push), (ideal_env, np.zeros((n, 1)))], 2 * sec)
    print(f"floor, windows in turn: CartSeesaw-v0 (default, n_sub = 1) {mine:.3e} / CartPole "
          f"{cp:.3e} = {mine / cp:.3f}")  # fmt: skip

    raw = single_step_us(CartSeesawEnv(duration=1e4), sec)
    wrapped = single_step_us(gym.make("cartseesaw/CartSeesaw-v0", duration=1e4), sec)
    work = kernel_ns_per_env(min(n, 4096), sec) / 1e3
    print(f"single env step: {raw:.2f} us unwrapped, {wrapped:.2f} us as gymnasium.make wraps it;")
    print(f"compiled work of one env-step {work:.2f} us, so Python overhead {raw - work:.2f} us "
          f"(unwrapped) and {wrapped - work:.2f} us (wrapped)")  # fmt: skip
    print(f"load at the end {os.getloadavg()[0]:.2f} (1 min)")


if __name__ == "__main__":
    main()
