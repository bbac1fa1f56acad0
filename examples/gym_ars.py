"""Learn to stabilise the ideal cart-seesaw from scratch with augmented random search (NumPy only).

ARS (Mania, Guy and Recht, 2018, "Simple random search provides a competitive approach to
reinforcement learning", V1-t): a linear policy a = clip(W · (obs / scale)); each iteration draws
``directions`` random perturbations δ, runs W ± ν·δ for one episode each, all of them side by
side in one vector env (one compiled step for every episode), and moves W along the
``top`` best directions weighted by their return differences. It starts from W = 0 (the seesaw
falls), needs no gradient and no library beyond NumPy, and ends with a policy compared with the
LQR on the same evaluation episodes.

Run ``python examples/gym_ars.py`` (under a minute on 2 shared cores); it prints the comparison
and writes the learning curve to ``docs/img/gym_ars_learning.png``. ``--iterations 2`` is a
smoke run.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from cartseesaw import make_controller
from cartseesaw.envs import CartSeesawVectorEnv
from cartseesaw.envs.policies import ControllerPolicy, evaluate

ENV_SETTINGS = {"duration": 3.0, "action_repeat": 5}
"""Training and evaluation episodes: 3 s, the action held 5 ms (600 steps)."""
OBS_SCALE = np.array([0.05, 0.2, 0.05, 0.5, 0.05, 0.05])
"""Typical sizes of the observation's entries [m, m/s, rad, rad/s, m, rad] (normalisation)."""


def linear_policy(weights: np.ndarray):
    """The policy of per-env weights (N, obs): a_i = clip(w_i · obs_i / scale)."""

    def act(obs: np.ndarray) -> np.ndarray:
        a = np.einsum("ij,ij->i", weights, obs / OBS_SCALE)
        return np.clip(a, -1.0, 1.0)[:, None]

    return act


def train(
    iterations: int = 100,
    directions: int = 16,
    top: int = 8,
    step_size: float = 0.02,
    noise: float = 0.03,
    seed: int = 0,
    log=print,
) -> tuple[np.ndarray, list[dict[str, float]]]:
    """Run ARS; return the learnt weights (obs,) and one history row per iteration."""
    env = CartSeesawVectorEnv(2 * directions, **ENV_SETTINGS)
    rng = np.random.default_rng(seed)
    w = np.zeros(env.single_observation_space.shape[0])
    history = []
    start = time.perf_counter()
    for it in range(iterations):
        delta = rng.standard_normal((directions, w.size))
        weights = np.concatenate([w + noise * delta, w - noise * delta])
        # Every perturbation meets the same episodes (seed per iteration): a paired comparison.
        out = evaluate(env, linear_policy(weights), seed=seed * 100_000 + it)
        plus, minus = out["return"][:directions], out["return"][directions:]
        best = np.argsort(-np.maximum(plus, minus))[:top]
        sigma = np.concatenate([plus[best], minus[best]]).std() + 1e-9
        w = w + step_size / (top * sigma) * ((plus[best] - minus[best]) @ delta[best])
        row = {
            "iteration": it + 1,
            "episodes": (it + 1) * 2 * directions,
            "mean_return": float(out["return"].mean()),
            "fell": float(out["terminated"].mean()),
            "seconds": time.perf_counter() - start,
        }
        history.append(row)
        log(
            f"iter {it + 1:3d}  episodes {row['episodes']:5d}  mean return "
            f"{row['mean_return']:9.3f}  fell {100 * row['fell']:5.1f} %  {row['seconds']:6.1f} s"
        )
    return w, history


def compare_with_lqr(w: np.ndarray, episodes: int = 64, seed: int = 12345) -> dict[str, dict]:
    """The learnt policy and the LQR (its own cost is the reward) on the same episodes."""
    env = CartSeesawVectorEnv(episodes, **ENV_SETTINGS)
    lqr = ControllerPolicy(make_controller("lqr", env.settings.controller_rig()), env)
    results = {
        "ars": evaluate(env, linear_policy(np.tile(w, (episodes, 1))), seed=seed),
        "lqr": evaluate(env, lqr, seed=seed, restart=lqr.restart),
    }
    return {
        name: {
            "mean_return": float(r["return"].mean()),
            "median_return": float(np.median(r["return"])),
            "fell_percent": float(100 * r["terminated"].mean()),
        }
        for name, r in results.items()
    }


def plot(history: list[dict[str, float]], baseline: dict[str, dict], path: Path) -> None:
    """The learning curve with the LQR's return on the evaluation episodes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    episodes = [h["episodes"] for h in history]
    fig, ax = plt.subplots(figsize=(6.0, 3.2), dpi=80)
    ax.plot(episodes, [h["mean_return"] for h in history], label="ARS, linear policy")
    ax.axhline(baseline["lqr"]["mean_return"], color="k", ls="--", label="LQR (evaluation)")
    ax.axhline(baseline["ars"]["mean_return"], color="tab:orange", ls=":",
               label="ARS final (evaluation)")  # fmt: skip
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_ylim(-300.0, 0.0)
    ax.set_xlabel("training episodes (3 s each)")
    ax.set_ylabel("mean return")
    ax.set_title("CartSeesaw-v0: learning to stabilise from scratch")
    ax.legend(loc="lower center", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """Train, compare with the LQR, write the figure."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--figure", type=Path, default=Path("docs/img/gym_ars_learning.png"))
    args = parser.parse_args(argv)
    w, history = train(args.iterations, seed=args.seed)
    summary = compare_with_lqr(w)
    print("weights:", np.array2string(w / OBS_SCALE, precision=3))
    for name, row in summary.items():
        print(f"{name}: mean return {row['mean_return']:.3f}, median {row['median_return']:.3f},"
              f" fell {row['fell_percent']:.1f} % of 64 evaluation episodes")  # fmt: skip
    if args.figure:
        args.figure.parent.mkdir(parents=True, exist_ok=True)
        plot(history, summary, args.figure)
        print("figure:", args.figure)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
