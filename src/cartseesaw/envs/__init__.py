"""Gymnasium environments of the cart-seesaw, registered when this package is imported.

- ``cartseesaw/CartSeesaw-v0``: the ideal rig (``paper`` preset, ideal force actuator).
- ``cartseesaw/CartSeesawPneumatic-v0``: the realistic rig (``pneumatic`` preset: valves,
  chambers, friction, tube delay, 12-bit sensors with noise and offsets).

``gymnasium.make("cartseesaw.envs:cartseesaw/CartSeesaw-v0")`` imports this package by itself
(Gymnasium 1.x's ``module:id`` form); after ``import cartseesaw.envs`` the plain id works, and
``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")`` gives the
compiled vector env. See docs/gym.md.
"""

from __future__ import annotations

from typing import Any

try:
    import gymnasium
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    from ..errors import DependencyNotInstalled

    raise DependencyNotInstalled(
        "the Gymnasium environments need gymnasium: pip install 'cartseesaw[gym]'"
    ) from exc

from .cartseesaw_env import CartSeesawEnv as CartSeesawEnv
from .cartseesaw_env import CartSeesawVectorEnv as CartSeesawVectorEnv
from .core import EnvSettings as EnvSettings

ENV_IDS: dict[str, dict[str, Any]] = {
    "cartseesaw/CartSeesaw-v0": {"rig": "paper"},
    "cartseesaw/CartSeesawPneumatic-v0": {"rig": "pneumatic"},
}
"""The registered ids and the settings each fixes."""


def register_envs() -> None:
    """Register :data:`ENV_IDS` with Gymnasium (idempotent)."""
    for env_id, kwargs in ENV_IDS.items():
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=env_id,
            entry_point="cartseesaw.envs.cartseesaw_env:CartSeesawEnv",
            vector_entry_point="cartseesaw.envs.cartseesaw_env:CartSeesawVectorEnv",
            kwargs=dict(kwargs),
        )


register_envs()

__all__ = ["ENV_IDS", "CartSeesawEnv", "CartSeesawVectorEnv", "EnvSettings", "register_envs"]
