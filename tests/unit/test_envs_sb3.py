"""The Stable-Baselines3 recipe (examples/gym_sb3.py), run only where SB3 is installed."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("gymnasium", reason="the gym extra is not installed")
pytest.importorskip("stable_baselines3", reason="Stable-Baselines3 is not installed (optional)")

EXAMPLE = Path(__file__).parents[2] / "examples" / "gym_sb3.py"


def test_sb3_checks_and_trains_on_the_env():
    import gymnasium as gym
    from stable_baselines3.common.env_checker import check_env

    spec = importlib.util.spec_from_file_location("gym_sb3", EXAMPLE)
    recipe = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(recipe)
    check_env(gym.make("cartseesaw/CartSeesaw-v0", **recipe.SETTINGS).unwrapped)
    model = recipe.train(timesteps=200, n_envs=2)
    result = recipe.compare(model, episodes=2)
    assert np.isfinite(result["sac"]) and result["lqr"] > result["sac"] - 1e6
