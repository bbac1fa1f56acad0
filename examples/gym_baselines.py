"""The LQR and the improved supervisory controller evaluated as policies in the Gymnasium envs.

Each controller drives every environment of a vector env through
:class:`cartseesaw.envs.policies.ControllerPolicy` (its force command over the env's
``force_limit`` is the action), on both rigs and the three tasks, against the zero policy. The
same seed gives every policy the same episodes (starting states, rigs, noise, set points, loads).

    PYTHONPATH=src python3 examples/gym_baselines.py --episodes 16
"""

from __future__ import annotations

import argparse

import numpy as np

from cartseesaw import make_controller
from cartseesaw.envs import CartSeesawVectorEnv
from cartseesaw.envs.policies import ControllerPolicy, evaluate

POLICIES = ("zero", "lqr", "supervisory-smooth")
TASKS = ("stabilise", "track", "load")


def run(rig: str, task: str, policy: str, episodes: int, seed: int) -> dict[str, float]:
    """Mean return and share of early ends of ``policy`` on ``episodes`` episodes."""
    observation = "estimate" if rig == "pneumatic" else "state"
    env = CartSeesawVectorEnv(episodes, rig=rig, task=task, observation=observation)
    if policy == "zero":
        out = evaluate(env, lambda obs: np.zeros((episodes, 1)), seed=seed)
    else:
        ctl = ControllerPolicy(make_controller(policy, env.settings.controller_rig()), env)
        out = evaluate(env, ctl, seed=seed, restart=ctl.restart)
    return {"mean_return": float(out["return"].mean()),
            "ended_early": float(100 * out["terminated"].mean())}  # fmt: skip


def main() -> None:
    """Print the table: mean return (share that ended early) per rig, task and policy."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=16)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    print(f"{'rig':10s} {'task':10s} " + " ".join(f"{p:>26s}" for p in POLICIES))
    for rig in ("paper", "pneumatic"):
        for task in TASKS:
            cells = []
            for policy in POLICIES:
                r = run(rig, task, policy, args.episodes, args.seed)
                cells.append(f"{r['mean_return']:10.3f} ({r['ended_early']:3.0f} % fell)")
            print(f"{rig:10s} {task:10s} " + " ".join(f"{c:>26s}" for c in cells))


if __name__ == "__main__":
    main()
