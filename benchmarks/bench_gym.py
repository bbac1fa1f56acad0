"""Throughput of the Gymnasium environments against Gymnasium's own ``CartPoleVectorEnv``, one run.

Side by side, at the same N and with the same step loop (a constant action, autoreset on):

- ``CartPoleVectorEnv`` (NumPy, Euler at 20 ms, one evaluation of its equations per env-step);
- ``cartseesaw/CartSeesaw-v0`` through ``gymnasium.make_vec(..., "vector_entry_point")`` at its
  defaults (1 ms samples, RK4 with ``n_sub = 10``: 40 evaluations of Eq. (3) per env-step), in
  one thread, with ``kernel="fast"`` (the RK4 across lanes of environments) and with
  ``n_sub = 1``;
- the same in one thread (on a loaded machine the parallel loop can lose to it);
- ``cartseesaw/CartSeesawPneumatic-v0`` at its defaults (13 states, valves, adapter, noise);
- one step of the single env (``CartSeesawEnv.step``, unwrapped and as ``gymnasium.make`` wraps
  it); its Python overhead is that time minus the compiled work of one env-step, measured as the
  serial kernel's time per env over a whole block.

    PYTHONPATH=src python3 benchmarks/bench_gym.py            # N = 4096
    PYTHONPATH=src python3 benchmarks/bench_gym.py --n 1024 --seconds 2
    NUMBA_THREADING_LAYER=workqueue PYTHONPATH=src python3 benchmarks/bench_gym.py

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
    """Env-steps per second of ``env.step(actions)`` over about ``seconds`` (after a warm-up)."""
    env.reset(seed=0)
    for _ in range(3):
        env.step(actions)
    steps = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        for _ in range(10):
            env.step(actions)
        steps += 10
    return steps * env.num_envs / (time.perf_counter() - start)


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
    """The compiled work of one env-step [ns]: the serial kernel over ``n`` envs, per env."""
    venv = gym.make_vec("cartseesaw/CartSeesaw-v0", num_envs=n,
                        vectorization_mode="vector_entry_point", duration=1e4)  # fmt: skip
    core = venv.unwrapped._core
    core.parallel = False
    venv.reset(seed=0)
    a = np.zeros((n, 1))
    core.step(a)
    steps = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        core.step(a)
        steps += 1
    return (time.perf_counter() - start) / (steps * n) * 1e9


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=4096, help="environments per vector env")
    parser.add_argument("--seconds", type=float, default=3.0, help="seconds per measurement")
    args = parser.parse_args()
    n, sec = args.n, args.seconds
    load = os.getloadavg()
    import numba

    print(f"N = {n}, {sec:g} s per row, {os.cpu_count()} CPUs, load {load[0]:.2f} (1 min)")

    rows = []
    cartpole = CartPoleVectorEnv(num_envs=n, max_episode_steps=500)
    base = rate(cartpole, np.ones(n, dtype=np.int64), sec)
    rows.append(("CartPoleVectorEnv (gymnasium, Euler 20 ms)", base))

    def ours(env_id: str, parallel: bool = True, **kw):
        env = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kw)
        env.unwrapped._core.parallel = parallel
        return rate(env, np.zeros((n, 1)), sec)

    ideal = "cartseesaw/CartSeesaw-v0"
    rows.append(("CartSeesaw-v0 (1 ms, RK4 n_sub = 10, default)", ours(ideal)))
    rows.append(("CartSeesaw-v0 (default, one thread)", ours(ideal, parallel=False)))
    rows.append(("CartSeesaw-v0 (kernel = fast)", ours(ideal, kernel="fast")))
    rows.append(("CartSeesaw-v0 (n_sub = 1)", ours(ideal, n_sub=1)))
    rows.append(("CartSeesaw-v0 (kernel = fast, n_sub = 1)", ours(ideal, kernel="fast", n_sub=1)))
    rows.append(
        ("CartSeesawPneumatic-v0 (1 ms, n_sub = 10, default)",
         ours("cartseesaw/CartSeesawPneumatic-v0", duration=1e3))
    )  # fmt: skip
    print(f"numba threading layer: {numba.threading_layer()}")
    print(f"{'vector env':52s} {'env-steps/s':>12s} {'/ CartPole':>10s}")
    for name, value in rows:
        print(f"{name:52s} {value:12.3e} {value / base:10.3f}")

    raw = single_step_us(CartSeesawEnv(duration=1e4), sec)
    wrapped = single_step_us(gym.make("cartseesaw/CartSeesaw-v0", duration=1e4), sec)
    work = kernel_ns_per_env(min(n, 4096), sec) / 1e3
    print(f"single env step: {raw:.2f} us unwrapped, {wrapped:.2f} us as gymnasium.make wraps it;")
    print(f"compiled work of one env-step {work:.2f} us, so Python overhead {raw - work:.2f} us "
          f"(unwrapped) and {wrapped - work:.2f} us (wrapped)")  # fmt: skip
    print(f"load at the end {os.getloadavg()[0]:.2f} (1 min)")


if __name__ == "__main__":
    main()
