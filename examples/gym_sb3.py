"""Recipe: train Stable-Baselines3's SAC on ``cartseesaw/CartSeesaw-v0`` and compare with the LQR.

Stable-Baselines3 is not a dependency of cartseesaw (it needs torch); install it yourself::

    python3 -m pip install "cartseesaw[gym]" stable-baselines3
    python3 examples/gym_sb3.py --timesteps 100000

SB3 vectorises single envs itself (``make_vec_env``, one Python env per worker), so it takes the
single ``CartSeesawEnv``, not the compiled vector env. A 10 ms action (``action_repeat=10``) and
3 s episodes keep an episode at 300 decisions. ``tests/unit/test_envs_sb3.py`` runs a short
version of this when SB3 is installed and skips in one line otherwise.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import cartseesaw.envs  # noqa: F401  (registers the ids)
from cartseesaw import make_controller
from cartseesaw.envs import CartSeesawVectorEnv
from cartseesaw.envs.policies import ControllerPolicy, evaluate

SETTINGS = {"action_repeat": 10, "duration": 3.0}


def train(timesteps: int, seed: int = 0, n_envs: int = 4):
    """A SAC model trained for ``timesteps`` env-steps on ``n_envs`` SB3 workers."""
    from stable_baselines3 import SAC
    from stable_baselines3.common.env_util import make_vec_env

    venv = make_vec_env(
        lambda: gym.make("cartseesaw/CartSeesaw-v0", **SETTINGS), n_envs=n_envs, seed=seed
    )
    model = SAC("MlpPolicy", venv, seed=seed, verbose=0)
    model.learn(total_timesteps=timesteps)
    return model


def compare(model, episodes: int = 32, seed: int = 1) -> dict[str, float]:
    """Mean return of the trained model and of the LQR on the same episodes."""
    env = CartSeesawVectorEnv(episodes, **SETTINGS)
    lqr = ControllerPolicy(make_controller("lqr", env.settings.controller_rig()), env)
    sac = evaluate(env, lambda obs: model.predict(obs, deterministic=True)[0], seed=seed)
    base = evaluate(env, lqr, seed=seed, restart=lqr.restart)
    return {"sac": float(np.mean(sac["return"])), "lqr": float(np.mean(base["return"]))}


def main() -> None:
    """Train, then print the comparison."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=100_000)
    args = parser.parse_args()
    model = train(args.timesteps)
    print(compare(model))


if __name__ == "__main__":
    main()
