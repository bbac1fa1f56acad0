"""Controllers as policies, and episodes evaluated with them: the baselines of the envs.

:class:`ControllerPolicy` turns any controller object (``initial_state``/``step``) into a policy
of a vector env: the observation's first four entries are the estimate it is given (use
``observation="state"`` or ``"estimate"``), the reference row comes from the env, and the force
command becomes the action ``cmd / force_limit``. :func:`evaluate` runs whole episodes of any
policy on a vector env and returns each environment's first return.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ..controllers.base import AbstractController
from ..errors import field_error


class ControllerPolicy:
    """A controller as a policy of a :class:`~cartseesaw.envs.CartSeesawVectorEnv`.

    Parameters
    ----------
    controller : AbstractController
        Any controller; one state per environment is threaded through its ``step``.
    env : CartSeesawVectorEnv
        The (unwrapped) vector env it drives, with a force action and an observation of the
        state or the estimate.
    """

    def __init__(self, controller: AbstractController, env: Any) -> None:
        core = env.unwrapped._core
        if core.settings.action != "force" or core.settings.observation == "sensors":
            raise field_error(
                "env",
                f"action={core.settings.action}, observation={core.settings.observation}",
                "a force action and observation 'state' or 'estimate' for a controller policy",
            )
        self.controller = controller
        self.core = core
        self.states = [controller.initial_state() for _ in range(core.num_envs)]

    def restart(self, mask: np.ndarray) -> None:
        """Restart the controller state of the environments in ``mask`` (their episode began)."""
        for i in np.flatnonzero(mask):
            self.states[i] = self.controller.initial_state()

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The actions (N, 1) for the observations (N, obs_size) of the env's current sample."""
        core = self.core
        actions = np.empty((core.num_envs, 1))
        for i in range(core.num_envs):
            ref = core.ref_rows[i, core.ri[i]]
            state = self.states[i]
            cmd, self.states[i] = self.controller.step(state, obs[i, :4], ref, core.time(i))
            actions[i, 0] = cmd / core.limit
        return np.clip(actions, -1.0, 1.0)


def evaluate(
    env: Any,
    policy: Callable[[np.ndarray], np.ndarray],
    *,
    seed: int = 0,
    restart: Callable[[np.ndarray], None] | None = None,
) -> dict[str, np.ndarray]:
    """Run one episode in every environment of ``env``; its return, length and how it ended.

    ``env`` is a vector env in ``AutoresetMode.NEXT_STEP``, reset here with ``seed`` (so two
    policies evaluated with the same seed meet the same starting states, rigs and noise).
    ``restart(mask)`` is called at the reset, as a stateful policy needs.

    Returns
    -------
    dict with ``return`` (N,), ``steps`` (N,), ``terminated`` (N,) arrays.
    """
    obs, _ = env.reset(seed=seed)
    n = env.num_envs
    if restart is not None:
        restart(np.ones(n, dtype=bool))
    total = np.zeros(n)
    steps = np.zeros(n, dtype=np.int64)
    running = np.ones(n, dtype=bool)
    ended = np.zeros(n, dtype=bool)
    while running.any():
        obs, reward, term, trunc, _ = env.step(policy(obs))
        total[running] += reward[running]
        steps[running] += 1
        ended[running] = term[running]
        running &= ~(term | trunc)
    return {"return": total, "steps": steps, "terminated": ended}
